# End-to-end test of training on pairs from a reconstruction (issue 31 item 2):
#   cmake -DRCM=<rcm> -DWORK=<folder> -DPHOTO=<an image file> -P reconstruction_cli_test.cmake
# Writes a tiny COLMAP text model of a plane Z = 20 seen by three cameras
# translated along x (identity rotations, PINHOLE f = 400 at 800x640, the
# COLMAP principal point 400.5, 320.5 = rcm's 400, 320), whose images are
# copies of PHOTO (the geometry is what is tested, not the picture), then runs
#   rcm pack --colmap-model, rcm pack (photos), rcm train --depth-pack --steps 2
# and checks the pairs, the description line and the checkpoint.
file(REMOVE_RECURSE ${WORK})
file(MAKE_DIRECTORY ${WORK}/model ${WORK}/images ${WORK}/photos)
file(WRITE ${WORK}/model/cameras.txt "# Camera list\n1 PINHOLE 800 640 400 400 400.5 320.5\n")
# View i sees X + tx_i in [-20, 19] (40 of 68 columns) and Y in [-16, 15]:
# u = 20 (X + tx) + 400, v = 20 Y + 320 (rcm pixels). Points seen twice have
# 3-D points: 26, 40 and 26 columns per view, so neighbours overlap 1 (kept
# with --max-overlap 1) and views 0, 2 share 12 / 26.
set(txs 0 -14 -28)
set(images_txt "")
set(tracks_of "")
foreach(i 0 1 2)
  list(GET txs ${i} tx)
  math(EXPR id "${i} + 1")
  string(APPEND images_txt "${id} 1 0 0 0 ${tx} 0 0 1 view${i}.png\n")
  set(line "")
  set(k 0)
  foreach(y RANGE -16 15)
    math(EXPR v "20 * ${y} + 320")
    foreach(c RANGE -20 19)
      math(EXPR x "${c} - ${tx}")
      math(EXPR u "20 * ${c} + 400")
      # Points with X in [-6, 33] are seen by two or three views.
      if(x GREATER_EQUAL -6 AND x LESS_EQUAL 33)
        math(EXPR pid "(${y} + 16) * 100 + ${x} + 50")
        string(APPEND line "${u}.5 ${v}.5 ${pid} ")
        string(APPEND track_${pid} " ${id} ${k}")
        if(NOT DEFINED seen_${pid})
          set(seen_${pid} ON)
          list(APPEND tracks_of ${pid})
        endif()
      else()
        string(APPEND line "${u}.5 ${v}.5 -1 ")
      endif()
      math(EXPR k "${k} + 1")
    endforeach()
  endforeach()
  string(APPEND images_txt "${line}\n")
  configure_file(${PHOTO} ${WORK}/images/view${i}.png COPYONLY)
endforeach()
file(WRITE ${WORK}/model/images.txt "${images_txt}")
set(points_txt "")
foreach(pid IN LISTS tracks_of)
  math(EXPR y "${pid} / 100 - 16")
  math(EXPR x "${pid} % 100 - 50")
  string(APPEND points_txt "${pid} ${x} ${y} 20 128 128 128 0.5${track_${pid}}\n")
endforeach()
file(WRITE ${WORK}/model/points3D.txt "${points_txt}")
configure_file(${PHOTO} ${WORK}/photos/a.png COPYONLY)
configure_file(${PHOTO} ${WORK}/photos/b.png COPYONLY)

function(run expect_regex)
  execute_process(COMMAND ${RCM} ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out
                  ERROR_VARIABLE err)
  message("rcm ${ARGN}\n${out}${err}")
  if(NOT rc STREQUAL "0")
    message(FATAL_ERROR "exit status ${rc}")
  endif()
  if(NOT "${out}${err}" MATCHES "${expect_regex}")
    message(FATAL_ERROR "output does not match '${expect_regex}'")
  endif()
endfunction()

run("packed 3 depth pairs \\(3 of 3 images, dense depth, long side 320; overlap min 0.46 median 1.00 max 1.00"
    pack --colmap-model ${WORK}/model --images ${WORK}/images --output ${WORK}/depth.safetensors
    --max-side 320 --max-overlap 1)
run("packed 2 photos" pack ${WORK}/photos --output ${WORK}/photos.safetensors --max-side 200
    --val-fraction 0)
run("mixed: 1.00 of depth pairs: 3 pairs.*step 2/2, checkpoint"
    train --photos ${WORK}/photos.safetensors --depth-pack ${WORK}/depth.safetensors
    --depth-share 1 --depth-max-side 160 --size 128x96 --steps 2 --batch 2 --max-keypoints 64 --pad-keypoints 64
    --validate-every 0 --workers 1 --threads 1 --output ${WORK}/run)
file(GLOB checkpoints ${WORK}/run/*.safetensors ${WORK}/run/*/*.safetensors)
if(NOT checkpoints)
  message(FATAL_ERROR "no checkpoint in ${WORK}/run")
endif()
message("checkpoints: ${checkpoints}")
