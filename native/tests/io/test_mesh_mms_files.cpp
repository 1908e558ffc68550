// Mesh files and .mms parameter files: reading, writing, errors naming file and line.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "musclerig/core/errors.h"
#include "musclerig/io/mesh_io.h"
#include "musclerig/io/mms_io.h"
#include "musclerig/io/template_io.h"
#include "musclerig/mesh/trimesh.h"
#include "musclerig/muscle/action_line.h"
#include "musclerig/muscle/binding.h"
#include "musclerig/muscle/resample.h"
#include "musclerig/muscle/system.h"
#include "musclerig/muscle/wrapping.h"
#include "musclerig/skeleton/kinematics.h"
#include "musclerig/skeleton/rotation.h"

using namespace musclerig;
using namespace musclerig::muscle;

namespace {

}  // namespace

TEST(MeshFiles, BrokenMeshesAreNamed) {
  mesh::TriMesh e = mesh::ellipsoid(10, 10, 20, 6, 8);
  const std::string dir = ::testing::TempDir();
  io::write_obj(dir + "/ok.obj", e.V, e.F);
  mesh::TriMesh back = io::read_mesh(dir + "/ok.obj");
  mesh::validate_closed(back);
  EXPECT_EQ(back.F.rows(), e.F.rows());
  mesh::Faces open = e.F.topRows(e.F.rows() - 1);
  io::write_obj(dir + "/open.obj", e.V, open);
  mesh::TriMesh o = io::read_mesh(dir + "/open.obj");
  try {
    mesh::validate_closed(o);
    FAIL();
  } catch (const ValidationError& err) {
    EXPECT_NE(std::string(err.what()).find("not closed"), std::string::npos) << err.what();
    EXPECT_NE(std::string(err.what()).find("open.obj"), std::string::npos) << err.what();
  }
  std::ofstream(dir + "/bad.iv") << "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 x 0 ] }\n";
  try {
    io::read_mesh(dir + "/bad.iv");
    FAIL();
  } catch (const ParseError& err) {
    EXPECT_EQ(err.line(), 2);
  }
  // A face index far beyond any int (found by fuzzing): an error at its line, not a wrapped index.
  std::ofstream(dir + "/huge.iv") << "#Inventor V2.1 ascii\nCoordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }\n"
                                  << "IndexedFaceSet { coordIndex [ 0, 1,\n 6e123, -1 ] }\n";
  try {
    io::read_mesh(dir + "/huge.iv");
    FAIL();
  } catch (const ParseError& err) {
    EXPECT_EQ(err.line(), 4);
    EXPECT_NE(std::string(err.what()).find("whole numbers"), std::string::npos) << err.what();
  }
  EXPECT_THROW(io::read_mesh(dir + "/missing.obj"), ParseError);
}

TEST(MmsFiles, ReadWriteAndErrorsWithLineNumbers) {
  const std::string fig =
      ".IV FILE NAME = triceps_longhead.iv\nTIME STEP FOR THE SIMULATION = 0.4\nDEGREE OF SUBDIVISION IN X = 8\n"
      "DEGREE OF SUBDIVISION IN Y = 7\nELASTICITY CONSTANT (H) = 0.0\nELASTICITY CONSTANT (V) = 5.0\n"
      "CURVATURE CONSTANT (H) = 0.0\nCURVATURE CONSTANT (V) = 5.0\nTOTAL MASS = 16.0\nDAMPING = 0.5\n"
      "LENGTH STEPSIZE = 0.5\n";
  MuscleParams p = io::parse_mms(fig, "t.mms");
  EXPECT_EQ(p.mesh_file, "triceps_longhead.iv");
  EXPECT_EQ(p.points, 8);
  EXPECT_EQ(p.slices, 7);
  EXPECT_DOUBLE_EQ(p.total_mass, 16.0);
  EXPECT_EQ(io::write_mms(p), fig);
  struct Bad {
    std::string text;
    int line;
    const char* fragment;
  } bad[] = {
      {fig + "COLOR = red\n", 12, "unknown key"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = heavy\n", 2, "needs a number"},
      {".IV FILE NAME = a.iv\nDAMPING 0.5\n", 2, "KEY = value"},
      {".IV FILE NAME = a.iv\nDEGREE OF SUBDIVISION IN X = 7.5\n", 2, "whole number"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = 1\nTOTAL MASS = 2\n", 3, "twice"},
      {".IV FILE NAME = a.iv\nTOTAL MASS = -3\n", 2, "out of range"},
      {"TOTAL MASS = 3\n", 1, ".IV FILE NAME"},
  };
  for (const Bad& b : bad) {
    try {
      io::parse_mms(b.text, "bad.mms");
      ADD_FAILURE() << b.text;
    } catch (const ParseError& e) {
      EXPECT_EQ(e.line(), b.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(b.fragment), std::string::npos) << e.what();
    }
  }
}
