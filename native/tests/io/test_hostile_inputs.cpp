// Readers that cannot crash or run away (issue 18): hostile inputs end in a named error at their
// file, line and column, before anything is allocated for what they claim.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <string>

#include "musclerig/core/errors.h"
#include "musclerig/io/block_format.h"
#include "musclerig/io/limits.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/io/model_file.h"
#include "musclerig/skin/params.h"

using namespace musclerig;

namespace {

std::string write(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path, std::ios::binary) << text;
  return path;
}

// The ParseError reading `path` throws (a failure when it reads).
ParseError mesh_error(const std::string& path) {
  try {
    io::read_mesh(path);
  } catch (const ParseError& e) {
    return e;
  }
  ADD_FAILURE() << path << " was read";
  return ParseError(path, 0, 0, "");
}

}  // namespace

TEST(Limits, CountsAreCheckedAgainstTheBytesLeft) {
  EXPECT_NO_THROW(io::check_count_fits(10, 6, 60, "f", {2, 1}, "vertices"));
  try {
    io::check_count_fits(2000000000, 6, 20, "f.off", {2, 1}, "vertices");
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_NE(e.message().find("2000000000 vertices cannot fit in the file"), std::string::npos) << e.what();
  }
  EXPECT_THROW(io::check_count_fits(-1, 6, 20, "f", {1, 1}, "faces"), ParseError);
  EXPECT_THROW(io::check_count_fits(INT64_MAX, 8, INT64_MAX, "f", {1, 1}, "faces"), ParseError);  // no overflow
  EXPECT_EQ(io::checked_mul(1 << 20, 1 << 20, "f", {1, 1}, "bytes"), std::int64_t(1) << 40);
  EXPECT_THROW(io::checked_mul(INT64_MAX / 2, 3, "f", {1, 1}, "bytes"), ParseError);
  const int F[] = {0, 1, 2, 0, 1, 7};
  EXPECT_NO_THROW(io::check_face_indices(F, 1, 3, 3, "m"));
  try {
    io::check_face_indices(F, 2, 3, 3, "mesh 'm'");
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_STREQ(e.what(), "mesh 'm': faces: row 1 names vertex 7, out of range for 3 vertices");
  }
}

TEST(HostileInputs, IvIndexPastASecondPointBlockDoesNotOverflow) {
  const std::string path =
      write("over.iv", "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }\n"
                       "Coordinate3 { point [ 0 0 1 ] }\nIndexedFaceSet { coordIndex [ 0,\n 2147483647, 0, -1 ] }\n");
  const ParseError e = mesh_error(path);
  EXPECT_EQ(e.line(), 5);
  EXPECT_EQ(e.column(), 2);
  EXPECT_NE(e.message().find("out of range"), std::string::npos) << e.what();
}

TEST(HostileInputs, BlocksNestedPastTheLimitAreRefusedAtTheirLine) {
  const auto nested = [](int depth) {
    std::string s;
    for (int k = 0; k < depth; ++k) s += "A{\n";
    s += "1 /* x */\n";
    for (int k = 0; k < depth; ++k) s += "}\n";
    return s;
  };
  EXPECT_NO_THROW(io::parse_blocks(nested(io::kMaxBlockDepth), "ok.tpl"));
  try {
    io::parse_blocks(nested(io::kMaxBlockDepth + 1), "deep.tpl");
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_EQ(e.line(), io::kMaxBlockDepth + 1);
    EXPECT_NE(e.message().find("nested deeper than 64"), std::string::npos) << e.what();
  }
  // 200,000 levels (the hostile tester's 20,000 ten times over): an error, not a stack overflow.
  std::string deep;
  for (int k = 0; k < 200000; ++k) deep += "A{";
  EXPECT_THROW(io::parse_blocks(deep, "deep.tpl"), ParseError);
}

TEST(HostileInputs, HugeCountsAreRefusedBeforeAllocating) {
  const struct {
    const char* name;
    std::string text;
    int line;
  } cases[] = {
      {"v.off", "OFF\n2000000000 1 0\n0 0 0\n", 2},
      {"corners.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n1000000000 0 1 2\n", 6},
      {"v.ply", "ply\nformat ascii 1.0\nelement vertex 2000000000\nproperty float x\nproperty float y\n"
                "property float z\nend_header\n0 0 0\n", 3},
      {"f.stl", std::string(80, 'x') + std::string("\x00\x94\x35\x77", 4) + std::string(50, '\0'), 1},
  };
  for (const auto& c : cases) {
    const ParseError e = mesh_error(write(c.name, c.text));
    EXPECT_EQ(e.line(), c.line) << e.what();
    EXPECT_NE(e.message().find("cannot fit in the file"), std::string::npos) << e.what();
  }
}

TEST(HostileInputs, NonFiniteNumbersAndBadIndicesAreRefusedWhereTheyStand) {
  const struct {
    const char* name;
    const char* text;
    int line, column;
    const char* fragment;
  } cases[] = {
      {"nan.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n", 2, 5, "not a finite number"},
      {"far.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 999999\n", 4, 7, "out of range"},
      {"inf.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 inf 0\n3 0 1 2\n", 5, 3, "not a finite number"},
      {"far.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", 6, 7, "out of range"},
      {"nan.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 nan\nendloop\n"
                  "endfacet\nendsolid s\n", 6, 12, "not a finite number"},
  };
  for (const auto& c : cases) {
    const ParseError e = mesh_error(write(c.name, c.text));
    EXPECT_EQ(e.line(), c.line) << e.what();
    EXPECT_EQ(e.column(), c.column) << e.what();
    EXPECT_NE(e.message().find(c.fragment), std::string::npos) << e.what();
  }
  try {
    io::parse_model_file("inst skeleton 1 { high nan , } ;", "m.M");
    FAIL();
  } catch (const ParseError& e) {
    EXPECT_EQ(e.column(), 24);
    EXPECT_NE(e.message().find("not a finite number"), std::string::npos) << e.what();
  }
}

TEST(HostileInputs, GoodMeshesStillRead) {
  const mesh::TriMesh q = io::read_mesh(write("q.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2/2 3//3 -1\n"));
  EXPECT_EQ(q.V.rows(), 4);
  ASSERT_EQ(q.F.rows(), 2);
  EXPECT_EQ(q.F(1, 2), 3);
  const mesh::TriMesh o = io::read_mesh(write("q.off", "OFF 4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n"));
  EXPECT_EQ(o.F, q.F);
  EXPECT_EQ(o.V, q.V);
}

// Fuzz finding skin-1 (docs/fuzzing.md): an Int skin setting given NaN or 1e300 was cast to int
// (undefined; UBSan float-cast-overflow). Refused by name before the cast; in range it is rounded.
TEST(HostileInputs, IntSkinSettingsRefuseValuesNoIntHolds) {
  skin::SkinParams p;
  const int rays = skin::find_skin_param("rays");
  ASSERT_GE(rays, 0);
  for (double v : {std::numeric_limits<double>::quiet_NaN(), 1e300, -1e300, std::numeric_limits<double>::infinity(),
                   3e9}) {
    try {
      skin::set_skin_param(p, rays, v);
      FAIL() << v << " was set: " << p.rays;
    } catch (const ValidationError& e) {
      EXPECT_NE(std::string(e.what()).find("rays = "), std::string::npos) << e.what();
    }
  }
  skin::set_skin_param(p, rays, 23.6);
  EXPECT_EQ(p.rays, 24);
  skin::set_skin_param(p, rays, 1e6);  // an int, out of the setting's range: validate says so
  EXPECT_THROW(p.validate("skin"), ValidationError);
  const int real = skin::find_skin_param("ray_length");
  if (real >= 0) EXPECT_NO_THROW(skin::set_skin_param(p, real, 1e300));  // Real settings: validate's to refuse
}
