#include "rcm/sfm/colmap_database.h"

#include <sqlite3.h>

#include <filesystem>

#include "rcm/util/check.h"

namespace rcm {

namespace {

// COLMAP 3.8's schema (src/base/database.cc), table by table.
const char* const kSchema = R"SQL(
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL,
  prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL,
  cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL, rows INTEGER NOT NULL,
  cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL, F BLOB,
  E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)SQL";

constexpr int64_t kMaxImageId = 2147483647;

// A prepared statement, finalized on scope exit.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql) : db_(db) {
    RCM_CHECK(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr) == SQLITE_OK,
              "SQLite: cannot prepare '", sql, "': ", sqlite3_errmsg(db));
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  void Bind(int i, int64_t v) { Check(sqlite3_bind_int64(stmt_, i, v)); }
  void Bind(int i, const std::string& v) {
    Check(sqlite3_bind_text(stmt_, i, v.c_str(), -1, SQLITE_TRANSIENT));
  }
  void BindBlob(int i, const void* data, size_t bytes) {
    Check(sqlite3_bind_blob(stmt_, i, data, static_cast<int>(bytes), SQLITE_TRANSIENT));
  }
  // Steps once; true when a row came back.
  bool Step() {
    const int rc = sqlite3_step(stmt_);
    RCM_CHECK(rc == SQLITE_ROW || rc == SQLITE_DONE, "SQLite: ", sqlite3_errmsg(db_));
    return rc == SQLITE_ROW;
  }
  int64_t Int(int col) { return sqlite3_column_int64(stmt_, col); }

 private:
  void Check(int rc) { RCM_CHECK(rc == SQLITE_OK, "SQLite: ", sqlite3_errmsg(db_)); }
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

}  // namespace

int64_t ColmapPairId(int64_t id1, int64_t id2) {
  if (id1 > id2) std::swap(id1, id2);
  return id1 * kMaxImageId + id2;
}

ColmapDatabase::ColmapDatabase(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

ColmapDatabase::ColmapDatabase(ColmapDatabase&& other) noexcept
    : db_(other.db_), path_(std::move(other.path_)) {
  other.db_ = nullptr;
}

ColmapDatabase::~ColmapDatabase() {
  if (db_ != nullptr) sqlite3_close(db_);
}

ColmapDatabase ColmapDatabase::Create(const std::string& path) {
  std::error_code ec;
  RCM_CHECK(!std::filesystem::exists(path, ec), "COLMAP database ", path,
            " exists already; refusing to overwrite it");
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr) !=
      SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    RCM_THROW("cannot create COLMAP database ", path, ": ", msg);
  }
  ColmapDatabase out(db, path);
  out.Exec(kSchema);
  return out;
}

ColmapDatabase ColmapDatabase::Open(const std::string& path) {
  std::error_code ec;
  RCM_CHECK(std::filesystem::is_regular_file(path, ec), "COLMAP database ", path,
            " does not exist");
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    RCM_THROW("cannot open COLMAP database ", path, ": ", msg);
  }
  return ColmapDatabase(db, path);
}

void ColmapDatabase::Exec(const std::string& sql) const {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    const std::string msg = error ? error : "unknown error";
    sqlite3_free(error);
    RCM_THROW("SQLite error in ", path_, ": ", msg);
  }
}

void ColmapDatabase::Begin() { Exec("BEGIN TRANSACTION"); }
void ColmapDatabase::Commit() { Exec("COMMIT"); }

int64_t ColmapDatabase::AddCamera(const ColmapCamera& c) {
  RCM_CHECK(c.width > 0 && c.height > 0, "camera of size ", c.width, "x", c.height);
  const size_t expected = c.model == ColmapCameraModel::kPinhole ? 4 : c.model == ColmapCameraModel::kSimpleRadial ? 4 : 3;
  RCM_CHECK(c.params.size() == expected, "camera model ", static_cast<int>(c.model), " takes ",
            expected, " parameters, got ", c.params.size());
  Statement s(db_,
              "INSERT INTO cameras(model, width, height, params, prior_focal_length) VALUES(?, "
              "?, ?, ?, ?)");
  s.Bind(1, static_cast<int64_t>(c.model));
  s.Bind(2, c.width);
  s.Bind(3, c.height);
  s.BindBlob(4, c.params.data(), c.params.size() * sizeof(double));
  s.Bind(5, c.prior_focal_length ? 1 : 0);
  s.Step();
  return sqlite3_last_insert_rowid(db_);
}

int64_t ColmapDatabase::AddImage(const std::string& name, int64_t camera_id) {
  Statement s(db_, "INSERT INTO images(name, camera_id) VALUES(?, ?)");
  s.Bind(1, name);
  s.Bind(2, camera_id);
  s.Step();
  return sqlite3_last_insert_rowid(db_);
}

void ColmapDatabase::SetKeypoints(int64_t image_id, const std::vector<Point2f>& keypoints) {
  std::vector<float> data;
  data.reserve(2 * keypoints.size());
  for (const Point2f& p : keypoints) {
    data.push_back(p.x + 0.5f);
    data.push_back(p.y + 0.5f);
  }
  Statement s(db_, "INSERT OR REPLACE INTO keypoints(image_id, rows, cols, data) VALUES(?, ?, 2, ?)");
  s.Bind(1, image_id);
  s.Bind(2, static_cast<int64_t>(keypoints.size()));
  s.BindBlob(3, data.data(), data.size() * sizeof(float));
  s.Step();
}

void ColmapDatabase::SetMatches(int64_t id1, int64_t id2,
                                const std::vector<std::array<uint32_t, 2>>& matches) {
  // COLMAP stores a pair with the smaller id first.
  std::vector<uint32_t> data;
  data.reserve(2 * matches.size());
  for (const auto& m : matches) {
    data.push_back(id1 < id2 ? m[0] : m[1]);
    data.push_back(id1 < id2 ? m[1] : m[0]);
  }
  Statement s(db_, "INSERT OR REPLACE INTO matches(pair_id, rows, cols, data) VALUES(?, ?, 2, ?)");
  s.Bind(1, ColmapPairId(id1, id2));
  s.Bind(2, static_cast<int64_t>(matches.size()));
  s.BindBlob(3, data.data(), data.size() * sizeof(uint32_t));
  s.Step();
}

int64_t ColmapDatabase::Count(const std::string& table) const {
  Statement s(db_, "SELECT COUNT(*) FROM " + table);
  s.Step();
  return s.Int(0);
}

int64_t ColmapDatabase::VerifiedMatches() const {
  Statement s(db_, "SELECT COALESCE(SUM(rows), 0) FROM two_view_geometries WHERE rows > 0");
  s.Step();
  return s.Int(0);
}

}  // namespace rcm
