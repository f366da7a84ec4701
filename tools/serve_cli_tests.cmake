# Tests of `rcm serve` (included from tools/CMakeLists.txt): bad flags are
# one clear error line; the page in a real browser (Debian's Chromium through
# playwright-core, tests/browser/) and a minute of 8 concurrent clients
# (scripts/serve_load.py) against the real binary. The handlers themselves
# are tested in-process in src/rcm/serve/.
rcm_cli_test(serve_help 0 "--host.*--port.*--methods.*--workers.*--queue.*--max-upload-mb.*--max-pixels"
             COMMAND serve --help)
rcm_cli_test(serve_bad_method 1 "rcm: error: .*unknown matcher method 'surf'"
             COMMAND serve --methods sift,surf --port 0)
rcm_cli_test(serve_bad_weights_flag 1 "rcm: error: .*--weights takes METHOD=FILE"
             COMMAND serve --methods sift --weights rcm.safetensors --port 0)
rcm_cli_test(serve_missing_weights 1 "rcm: error: .*no_such_weights\\.safetensors"
             COMMAND serve --methods rcm --weights rcm=${out}/no_such_weights.safetensors --port 0)
rcm_cli_test(serve_bad_port nonzero "--port" COMMAND serve --port 70000)

set(RCM_SAMPLES /usr/share/doc/opencv-doc/examples/data)
find_program(RCM_NODE node)
if(RCM_NODE)
  # Exit 77 (skipped, with the reason) without Chromium, opencv-doc or
  # tests/browser/node_modules (.ci/run runs `npm ci` there).
  add_test(NAME serve/browser_page
           COMMAND ${RCM_NODE} ${PROJECT_SOURCE_DIR}/tests/browser/serve_page_test.mjs
                   --rcm $<TARGET_FILE:rcm> --out ${out}/serve_browser --images ${RCM_SAMPLES})
  set_tests_properties(serve/browser_page PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 900)
else()
  message(STATUS "serve: node not found; the browser test of rcm serve's page is not added")
endif()
add_test(NAME serve/load_8_clients_60s
         COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/scripts/serve_load.py
                 --rcm $<TARGET_FILE:rcm> --images ${RCM_SAMPLES} --clients 8 --seconds 60)
set_tests_properties(serve/load_8_clients_60s PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
