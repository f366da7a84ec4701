# header-only for now
