#include "rcm/sfm/colmap_database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstring>

#include "rcm/util/testing.h"

namespace rcm {
namespace {

TEST(ColmapDatabase, PairIdsAreColmaps) {
  EXPECT_EQ(ColmapPairId(1, 2), 2147483647ll + 2);
  EXPECT_EQ(ColmapPairId(2, 1), ColmapPairId(1, 2));
}

TEST(ColmapDatabase, WritesCamerasImagesKeypointsAndMatches) {
  const auto dir = testing::TempDir("colmap_database");
  const std::string path = (dir / "database.db").string();
  {
    ColmapDatabase db = ColmapDatabase::Create(path);
    db.Begin();
    ColmapCamera cam;
    cam.width = 640;
    cam.height = 480;
    cam.params = {768, 320, 240, 0};
    const int64_t c = db.AddCamera(cam);
    const int64_t a = db.AddImage("a.png", c), b = db.AddImage("b.png", c);
    db.SetKeypoints(a, {{0, 0}, {10.25f, 5.5f}});
    db.SetKeypoints(b, {{1, 2}, {3, 4}, {5, 6}});
    db.SetMatches(b, a, {{2, 1}, {0, 0}});  // given in (b, a) order
    db.Commit();
    EXPECT_EQ(db.Count("cameras"), 1);
    EXPECT_EQ(db.Count("images"), 2);
    EXPECT_EQ(db.Count("keypoints"), 2);
    EXPECT_EQ(db.Count("matches"), 1);
    EXPECT_EQ(db.VerifiedMatches(), 0);
  }
  // Read back with SQLite itself: COLMAP's layout.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT rows, cols, data FROM keypoints WHERE image_id = 1", -1,
                               &s, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(s, 0), 2);
  EXPECT_EQ(sqlite3_column_int(s, 1), 2);
  float k[4];
  std::memcpy(k, sqlite3_column_blob(s, 2), sizeof(k));
  EXPECT_FLOAT_EQ(k[0], 0.5f);  // COLMAP: pixel centres at +0.5
  EXPECT_FLOAT_EQ(k[2], 10.75f);
  EXPECT_FLOAT_EQ(k[3], 6.0f);
  sqlite3_finalize(s);
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT pair_id, rows, data FROM matches", -1, &s, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(s, 0), ColmapPairId(1, 2));
  uint32_t m[4];
  std::memcpy(m, sqlite3_column_blob(s, 2), sizeof(m));
  // Stored with the smaller image id (a = 1) first.
  EXPECT_EQ(m[0], 1u);
  EXPECT_EQ(m[1], 2u);
  EXPECT_EQ(m[2], 0u);
  EXPECT_EQ(m[3], 0u);
  sqlite3_finalize(s);
  sqlite3_close(db);
  testing::ExpectError([&] { ColmapDatabase::Create(path); }, "exists already; refusing to overwrite");
  testing::ExpectError([&] { ColmapDatabase::Open((dir / "none.db").string()); }, "does not exist");
}

}  // namespace
}  // namespace rcm
