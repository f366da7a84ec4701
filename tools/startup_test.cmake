# `rcm` starts without LibTorch (issue 20): neither the executable nor any
# library it links needs LibTorch (it loads librcm_torch_commands.so, or
# librcm_learned.so, when a command or method needs it), and a copy of the
# executable taken away from its LibTorch commands still lists them in
# --help, and says which file is missing when one is run.
#   cmake -DRCM=<path of rcm> -DWORK=<scratch folder> -P startup_test.cmake
execute_process(COMMAND ldd ${RCM} OUTPUT_VARIABLE libs RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "ldd ${RCM} failed: ${rc}")
endif()
if(libs MATCHES "lib(torch|c10)[^ ]*")
  message(FATAL_ERROR "rcm links LibTorch (${CMAKE_MATCH_0}), which costs 0.5 s of every start:\n${libs}")
endif()

file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK})
file(COPY ${RCM} DESTINATION ${WORK})
get_filename_component(name ${RCM} NAME)
execute_process(COMMAND ${WORK}/${name} --help RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0 OR NOT out MATCHES "train-descriptors")
  message(FATAL_ERROR "rcm --help without the LibTorch commands: status ${rc}, output:\n${out}${err}")
endif()
execute_process(COMMAND ${WORK}/${name} train --help RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 1 OR NOT err MATCHES "cannot load rcm's LibTorch commands: .*/librcm_torch_commands\\.so does not exist")
  message(FATAL_ERROR "rcm train without its module: expected status 1 and an error naming "
                      "librcm_torch_commands.so, got ${rc}:\n${out}${err}")
endif()
message("${err}")
