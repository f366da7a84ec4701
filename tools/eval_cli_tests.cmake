# Command-line tests of `rcm eval` (included from tools/CMakeLists.txt, which
# defines rcm_cli_test and ${out}). Small inputs are made in the build tree.
set(eval_out ${out}/eval)
file(MAKE_DIRECTORY ${eval_out})

rcm_cli_test(eval_help 0 "homography.*pose" COMMAND eval --help)
rcm_cli_test(eval_pose_help 0 "--resize.*--epi-threshold.*--scannet" COMMAND eval pose --help)

# A sequence folder without 1.*, one without H_1_k, a folder that does not exist.
file(MAKE_DIRECTORY ${eval_out}/no_reference)
file(WRITE ${eval_out}/no_reference/H_1_2 "1 0 0\n0 1 0\n0 0 1\n")
rcm_cli_test(eval_no_reference 1 "rcm: error: .*no_reference has no reference image 1\\.\\*"
             COMMAND eval homography --method sift ${eval_out}/no_reference)
rcm_cli_test(eval_missing_folder 1 "rcm: error: .*no_such_folder does not exist"
             COMMAND eval homography --method sift ${eval_out}/no_such_folder)
rcm_cli_test(eval_bad_method nonzero "--method" COMMAND eval homography --method surf ${eval_out})

# Pairs files: a short line is an error naming file and line; a missing image
# fails its pair and the run goes on.
file(WRITE ${eval_out}/bad_pairs.txt "# header\na.png b.png 0 0 1 0 0\n")
rcm_cli_test(eval_bad_pairs 1 "rcm: error: .*bad_pairs\\.txt line 2: 7 fields, expected 38"
             COMMAND eval pose --method sift ${eval_out}/bad_pairs.txt ${eval_out})
set(K "500 0 320 0 500 240 0 0 1")
file(WRITE ${eval_out}/missing_pairs.txt
     "missing0.png missing1.png 0 0 ${K} ${K} 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n")
# Every pair failed: the table and JSON are still written, and the exit status says so.
rcm_cli_test(eval_pose_missing_images 1
             "sift: 1 of 1 pairs failed.*missing0\\.png does not exist.*rcm: error: .*every pair failed"
             FILES ${eval_out}/missing.json
             COMMAND eval pose --method sift ${eval_out}/missing_pairs.txt ${eval_out}
                     --json ${eval_out}/missing.json)

# graf 1 -> 3 from OpenCV's samples as an HPatches-layout folder.
if(EXISTS ${RCM_SAMPLES}/graf1.png AND EXISTS ${RCM_SAMPLES}/graf3.png)
  set(seq ${eval_out}/samples/graf)
  configure_file(${RCM_SAMPLES}/graf1.png ${seq}/1.png COPYONLY)
  configure_file(${RCM_SAMPLES}/graf3.png ${seq}/3.png COPYONLY)
  file(WRITE ${seq}/H_1_3 "7.6285898e-01 -2.9922929e-01 2.2567123e+02\n"
                          "3.3443473e-01 1.0143901e+00 -7.6999973e+01\n"
                          "3.4663091e-04 -1.4364524e-05 1.0000000e+00\n")
  rcm_cli_test(eval_homography_samples 0
               "method +pairs +failed +acc@1.*\nsift +1 +0 .*\norb +1 +0 "
               FILES ${eval_out}/samples.json ${eval_out}/report/mma.png
                     ${eval_out}/report/homography_accuracy.png ${eval_out}/report/results.jsonl
                     ${eval_out}/report/summary.json ${eval_out}/report/matches/sift/graf_1-3.png
               COMMAND eval homography --method sift,orb ${eval_out}/samples --threads 2
                       --json ${eval_out}/samples.json --report ${eval_out}/report)
  # --seeds 3: the pair matched once, scored with seeds 4, 5 and 6, counted three times.
  rcm_cli_test(eval_homography_seeds 0
               "orb +3 +0 .*figures over 3 RANSAC seeds 4-6.*\\(1 pairs x 3\\)"
               COMMAND eval homography --method orb ${eval_out}/samples --threads 2 --seed 4
                       --seeds 3)
  rcm_cli_test(eval_bad_seeds 1 "--seeds must be >= 1, got 0"
               COMMAND eval homography --method orb ${eval_out}/samples --seeds 0)
endif()
