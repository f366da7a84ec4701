# util/: header-only helpers (rcm_util, no dependencies).
rcm_add_test(util parse SOURCES parse_test.cc LIBS rcm_util)
