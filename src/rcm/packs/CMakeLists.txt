# packs/: the training packs of rcm pack (rcm_learned: OpenCV and LibTorch),
# above io/ (images, photo folders) and train/ (the pack formats it reads):
# photo folders -> photo pack, a depth pair index -> depth pack.
target_sources(rcm_learned PRIVATE photo_folder_pack.cc depth_pairs_reader.cc)
rcm_add_test(packs photo_folder_pack SOURCES photo_folder_pack_test.cc LIBS rcm_learned)
rcm_add_test(packs depth_pairs_reader SOURCES depth_pairs_reader_test.cc LIBS rcm_learned)
