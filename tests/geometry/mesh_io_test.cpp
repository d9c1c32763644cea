// Mesh readers/writers: round trips for every format and flavour, frame flips, degenerate
// faces, rejection of bad input, and the real meshes in ../shared/data.
#include "gwsim/geometry/mesh_io.h"

#include "gwsim/core/error.h"
#include "gwsim/core/file_util.h"
#include "gwsim/core/mesh.h"
#include "test_support.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <string>

namespace gwsim::geometry {
namespace {

namespace fs = std::filesystem;

// A closed icosahedron (outward normals) at awkward, non-float-exact coordinates.
// Vertex order is the order of first use by the faces, so a merged STL reads back identically.
TriangleMesh icosahedron() {
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  const std::vector<std::array<int, 3>> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                             {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                             {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                             {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  std::vector<int> order(v.size(), -1);
  TriangleMesh m;
  for (const auto& face : f) {
    std::array<std::int32_t, 3> g;
    for (int c = 0; c < 3; ++c) {
      if (order[face[c]] < 0) {
        order[face[c]] = static_cast<int>(m.vertices.size());
        m.vertices.push_back(Eigen::Vector3d(100.123456789, -50.987654321, 20.4242424242) + 7.31 * v[face[c]]);
      }
      g[c] = order[face[c]];
    }
    m.faces.push_back(g);
  }
  TriangleMesh::ScalarArray thickness{"thickness", {}}, label{"wall label", {}};
  for (std::size_t i = 0; i < m.vertices.size(); ++i) {
    thickness.values.push_back(0.1 * std::sqrt(static_cast<double>(i) + 2.0));
    label.values.push_back(static_cast<double>(i % 3));
  }
  m.vertex_arrays = {thickness, label};
  return m;
}

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}
void write_bytes(const fs::path& p, const std::vector<std::uint8_t>& b) {
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

/// Expects read_mesh to throw InvalidInputError whose message names the file and contains `what`.
void expect_rejected(const fs::path& p, const std::string& what = "") {
  gwsim::test::expect_invalid_input(p, [&] { read_mesh(p); }, what);
}

struct Flavour {
  std::string name;
  std::string ext;
  FileEncoding encoding;
  bool double_precision;
  bool zlib;
  bool exact;          // positions bit-exact after the round trip
  bool keeps_arrays;   // vertex arrays survive
  std::string variant; // MeshReadReport::variant
};

class MeshRoundTrip : public ::testing::TestWithParam<Flavour> {};

TEST_P(MeshRoundTrip, PositionsFacesAndArraysSurvive) {
  const Flavour& fl = GetParam();
  const TriangleMesh mesh = icosahedron();
  const fs::path p = test::scratch_dir() / ("m." + fl.ext);
  MeshWriteOptions wo;
  wo.encoding = fl.encoding;
  wo.double_precision = fl.double_precision;
  wo.vtp_zlib = fl.zlib;
  write_mesh(p, mesh, wo);
  MeshReadReport rep;
  const TriangleMesh back = read_mesh(p, {}, &rep);
  EXPECT_EQ(rep.variant, fl.variant);
  EXPECT_EQ(rep.degenerate_faces_skipped, 0u);
  EXPECT_TRUE(rep.warnings.empty());
  ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
  EXPECT_EQ(back.faces, mesh.faces);
  for (std::size_t i = 0; i < mesh.vertices.size(); ++i)
    for (int c = 0; c < 3; ++c) {
      if (fl.exact) {
        EXPECT_EQ(back.vertices[i][c], mesh.vertices[i][c]);
      } else {
        EXPECT_NEAR(back.vertices[i][c], mesh.vertices[i][c], 1.2e-7 * std::abs(mesh.vertices[i][c]));
      }
    }
  if (fl.keeps_arrays) {
    ASSERT_EQ(back.vertex_arrays.size(), 2u);
    EXPECT_EQ(back.vertex_arrays[0].name, "thickness");
    EXPECT_EQ(back.vertex_arrays[1].name, fl.ext == "ply" ? "wall_label" : "wall label");
    EXPECT_EQ(back.vertex_arrays[0].values, mesh.vertex_arrays[0].values);
    EXPECT_EQ(back.vertex_arrays[1].values, mesh.vertex_arrays[1].values);
  } else {
    EXPECT_TRUE(back.vertex_arrays.empty());
  }
  const MeshTopology topo = analyze_topology(back);
  EXPECT_TRUE(topo.watertight());
  EXPECT_TRUE(topo.consistently_oriented());
  EXPECT_GT(enclosed_volume(back), 0.0);
}

INSTANTIATE_TEST_SUITE_P(
    AllFormats, MeshRoundTrip,
    ::testing::Values(Flavour{"StlBinary", "stl", FileEncoding::Binary, true, false, false, false, "binary"},
                      Flavour{"StlAscii", "stl", FileEncoding::Ascii, true, false, false, false, "ascii"},
                      Flavour{"Obj", "obj", FileEncoding::Ascii, true, false, true, false, "ascii"},
                      Flavour{"Off", "off", FileEncoding::Ascii, true, false, true, false, "ascii"},
                      Flavour{"PlyBinaryDouble", "ply", FileEncoding::Binary, true, false, true, true,
                              "binary_little_endian"},
                      Flavour{"PlyBinaryFloat", "ply", FileEncoding::Binary, false, false, false, true,
                              "binary_little_endian"},
                      Flavour{"PlyAscii", "ply", FileEncoding::Ascii, true, false, true, true, "ascii"},
                      Flavour{"PlyAsciiFloat", "ply", FileEncoding::Ascii, false, false, false, true, "ascii"},
                      Flavour{"VtpBinary", "vtp", FileEncoding::Binary, true, false, true, true, "binary"},
                      Flavour{"VtpBinaryZlib", "vtp", FileEncoding::Binary, true, true, true, true, "binary+zlib"},
                      Flavour{"VtpBinaryFloat", "vtp", FileEncoding::Binary, false, false, false, true, "binary"},
                      Flavour{"VtpAscii", "vtp", FileEncoding::Ascii, true, false, true, true, "ascii"}),
    [](const auto& info) { return info.param.name; });

TEST(MeshIo, RasFrameFlipsXAndYBothWays) {
  const TriangleMesh mesh = icosahedron();
  for (const char* ext : {"stl", "obj", "ply", "off", "vtp"}) {
    const fs::path p = test::scratch_dir() / (std::string("ras.") + ext);
    MeshWriteOptions wo;
    wo.file_frame = Frame::RAS;
    write_mesh(p, mesh, wo);
    const TriangleMesh as_lps = read_mesh(p);  // taken literally: the RAS numbers
    MeshReadOptions ro;
    ro.file_frame = Frame::RAS;
    const TriangleMesh as_ras = read_mesh(p, ro);
    ASSERT_EQ(as_lps.vertices.size(), mesh.vertices.size()) << ext;
    for (std::size_t i = 0; i < mesh.vertices.size(); ++i) {
      const double tol = 2e-5;  // STL stores float
      EXPECT_NEAR(as_lps.vertices[i].x(), -mesh.vertices[i].x(), tol) << ext;
      EXPECT_NEAR(as_lps.vertices[i].y(), -mesh.vertices[i].y(), tol) << ext;
      EXPECT_NEAR(as_lps.vertices[i].z(), mesh.vertices[i].z(), tol) << ext;
      EXPECT_NEAR((as_ras.vertices[i] - mesh.vertices[i]).norm(), 0.0, tol) << ext;
    }
    // A rotation about z, not a mirror: the surface still faces outward.
    EXPECT_GT(enclosed_volume(as_lps), 0.0) << ext;
  }
}

TEST(MeshIo, BinaryStlWhoseHeaderStartsWithSolidIsReadAsBinary) {
  const TriangleMesh mesh = icosahedron();
  const fs::path p = test::scratch_dir() / "solid.stl";
  write_mesh(p, mesh);
  auto bytes = read_file_bytes(p);
  const char hdr[] = "solid exported by a CAD tool";
  std::memcpy(bytes.data(), hdr, sizeof hdr - 1);
  write_bytes(p, bytes);
  MeshReadReport rep;
  const TriangleMesh back = read_mesh(p, {}, &rep);
  EXPECT_EQ(rep.variant, "binary");
  EXPECT_EQ(back.faces, mesh.faces);
  EXPECT_EQ(rep.stl_vertices_merged, 3 * mesh.faces.size() - mesh.vertices.size());
}

TEST(MeshIo, StlWithoutMergingKeepsThreeCornersPerFace) {
  const fs::path p = test::scratch_dir() / "nomerge.stl";
  write_mesh(p, icosahedron());
  MeshReadOptions ro;
  ro.merge_stl_vertices = false;
  const TriangleMesh back = read_mesh(p, ro);
  EXPECT_EQ(back.vertices.size(), 60u);
  EXPECT_EQ(analyze_topology(back).boundary_edges, 60u);  // triangle soup: every edge open
}

TEST(MeshIo, ObjCornerFormsNegativeIndicesPolygonsAndOtherRecords) {
  const fs::path p = test::scratch_dir() / "forms.obj";
  write_text(p,
             "# comment\nmtllib x.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\n"
             "vt 0 0\nvt 1 0\nvn 0 0 1\ng group\nusemtl red\ns off\n"
             "f 1/1 2/2 3/1\n"       // v/vt
             "f 1//1 3//1 4//1\n"    // v//vn
             "f -4/1/1 -3/2/1 -2/1/1 -1/1/1\n"  // negative, v/vt/vn, a quad
             "l 1 2\n"
             "v 2 0 0\nv 2 1 0\nf 2 5 6 3\n");  // quad after more vertices
  MeshReadReport rep;
  const TriangleMesh m = read_mesh(p, {}, &rep);
  ASSERT_EQ(m.vertices.size(), 6u);
  const std::vector<std::array<std::int32_t, 3>> expected = {{0, 1, 2}, {0, 2, 3}, {0, 1, 2}, {0, 2, 3},
                                                             {1, 4, 5}, {1, 5, 2}};
  EXPECT_EQ(m.faces, expected);
  EXPECT_EQ(rep.polygons_triangulated, 2u);
  EXPECT_EQ(rep.degenerate_faces_skipped, 0u);
}

TEST(MeshIo, DegenerateFacesAreSkippedWithAWarning) {
  const fs::path dir = test::scratch_dir();
  // OBJ: a repeated corner, a two-corner face, a quad that collapses to a triangle.
  write_text(dir / "d.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 2\nf 2 3\nf 1 2 2 3\n");
  MeshReadReport rep;
  TriangleMesh m = read_mesh(dir / "d.obj", {}, &rep);
  EXPECT_EQ(m.faces.size(), 2u);
  EXPECT_EQ(rep.degenerate_faces_skipped, 2u);
  ASSERT_EQ(rep.warnings.size(), 1u);
  EXPECT_NE(rep.warnings[0].find("degenerate"), std::string::npos);

  // STL: a triangle whose corners merge (two identical positions).
  TriangleMesh t = icosahedron();
  t.vertices.push_back(t.vertices[0]);  // same position, new index: merged on read
  t.faces.push_back({0, static_cast<std::int32_t>(t.vertices.size() - 1), 1});
  t.vertex_arrays.clear();
  write_mesh(dir / "d.stl", t);
  m = read_mesh(dir / "d.stl", {}, &rep);
  EXPECT_EQ(m.faces.size(), 20u);
  EXPECT_EQ(rep.degenerate_faces_skipped, 1u);
  EXPECT_FALSE(rep.warnings.empty());

  // PLY and OFF go through the same builder.
  write_text(dir / "d.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 2 2 1\n");
  m = read_mesh(dir / "d.off", {}, &rep);
  EXPECT_EQ(m.faces.size(), 1u);
  EXPECT_EQ(rep.degenerate_faces_skipped, 1u);
}

// PLY written by hand: big-endian, extra properties of every size, a list on the vertex, an
// unrelated element between vertex and face, uchar and int list counts, a quad.
TEST(MeshIo, PlyBigEndianSkipsOtherPropertiesAndElements) {
  std::string header =
      "ply\r\nformat binary_big_endian 1.0\r\ncomment hand made\r\nelement vertex 4\r\n"
      "property float x\r\nproperty uchar red\r\nproperty double y\r\nproperty list uchar short junk\r\n"
      "property float z\r\nproperty ushort quality\r\n"
      "element edge 1\r\nproperty int a\r\nproperty int b\r\n"
      "element face 2\r\nproperty list uint int vertex_indices\r\nproperty uchar flags\r\nend_header\r\n";
  std::vector<std::uint8_t> b(header.begin(), header.end());
  auto be = [&](auto v) {
    std::uint8_t tmp[sizeof v];
    std::memcpy(tmp, &v, sizeof v);
    for (std::size_t i = 0; i < sizeof v; ++i) b.push_back(tmp[sizeof v - 1 - i]);
  };
  const double xs[4] = {0.5, 10.25, 10.25, 0.5}, ys[4] = {-3.0, -3.0, 7.125, 7.125};
  for (int i = 0; i < 4; ++i) {
    be(static_cast<float>(xs[i]));
    be(static_cast<std::uint8_t>(200 + i));
    be(ys[i]);
    be(static_cast<std::uint8_t>(2));
    be(static_cast<std::int16_t>(-1));
    be(static_cast<std::int16_t>(7));
    be(static_cast<float>(1.5f * i));
    be(static_cast<std::uint16_t>(1000 + i));
  }
  be(std::int32_t{0});
  be(std::int32_t{1});
  be(std::uint32_t{4});
  for (int i : {0, 1, 2, 3}) be(std::int32_t{i});
  be(std::uint8_t{9});
  be(std::uint32_t{3});
  for (int i : {0, 2, 3}) be(std::int32_t{i});
  be(std::uint8_t{9});
  const fs::path p = test::scratch_dir() / "be.ply";
  write_bytes(p, b);
  MeshReadReport rep;
  const TriangleMesh m = read_mesh(p, {}, &rep);
  EXPECT_EQ(rep.variant, "binary_big_endian");
  ASSERT_EQ(m.vertices.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(m.vertices[i], Eigen::Vector3d(xs[i], ys[i], 1.5 * i));
  }
  const std::vector<std::array<std::int32_t, 3>> expected = {{0, 1, 2}, {0, 2, 3}, {0, 2, 3}};
  EXPECT_EQ(m.faces, expected);
  ASSERT_EQ(m.vertex_arrays.size(), 2u);
  EXPECT_EQ(m.vertex_arrays[0].name, "red");
  EXPECT_EQ(m.vertex_arrays[0].values, (std::vector<double>{200, 201, 202, 203}));
  EXPECT_EQ(m.vertex_arrays[1].name, "quality");
  EXPECT_EQ(m.vertex_arrays[1].values, (std::vector<double>{1000, 1001, 1002, 1003}));
}

TEST(MeshIo, OffVariantsWithCommentsColoursAndCountsOnTheHeaderLine) {
  const fs::path p = test::scratch_dir() / "c.off";
  write_text(p, "COFF 4 1 0\n# corners\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n\n1 1 0 0 0 255 255\n"
                "0 1 0 1 1 1 255\n4 0 1 2 3 0.5 0.5 0.5\n");
  const TriangleMesh m = read_mesh(p);
  EXPECT_EQ(m.vertices.size(), 4u);
  EXPECT_EQ(m.faces.size(), 2u);
  EXPECT_EQ(m.vertices[2], Eigen::Vector3d(1, 1, 0));
}

// ------------------------------------------------------------------ VTP flavours by hand

// Builds a .vtp of a unit square (two triangles as one quad polygon + one strip) with every
// array in appended data: raw or base64, UInt32/UInt64 header, optional zlib, either byte order.
std::string appended_vtp(bool base64, bool header64, bool zlib, bool big_endian, std::vector<std::uint8_t>& blob) {
  auto put = [&](std::vector<std::uint8_t>& out, const void* v, std::size_t n) {
    const auto* p = static_cast<const std::uint8_t*>(v);
    if (big_endian)
      for (std::size_t i = 0; i < n; ++i) out.push_back(p[n - 1 - i]);
    else
      out.insert(out.end(), p, p + n);
  };
  auto header_word = [&](std::vector<std::uint8_t>& out, std::uint64_t v) {
    if (header64) put(out, &v, 8);
    else {
      const auto w = static_cast<std::uint32_t>(v);
      put(out, &w, 4);
    }
  };
  const char* kB64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  auto b64 = [&](const std::vector<std::uint8_t>& d) {
    std::string s;
    for (std::size_t i = 0; i < d.size(); i += 3) {
      std::uint32_t v = d[i] << 16;
      if (i + 1 < d.size()) v |= d[i + 1] << 8;
      if (i + 2 < d.size()) v |= d[i + 2];
      s += kB64[(v >> 18) & 63];
      s += kB64[(v >> 12) & 63];
      s += i + 1 < d.size() ? kB64[(v >> 6) & 63] : '=';
      s += i + 2 < d.size() ? kB64[v & 63] : '=';
    }
    return s;
  };
  std::string xml_arrays;
  std::string text_blob;
  blob.clear();
  auto add_array = [&](const std::string& head, const std::vector<std::uint8_t>& payload) {
    std::vector<std::uint8_t> rec;
    if (zlib) {
      const auto c = deflate_bytes(payload.data(), payload.size());
      header_word(rec, 1);
      header_word(rec, payload.size());
      header_word(rec, payload.size());
      header_word(rec, c.size());
      rec.insert(rec.end(), c.begin(), c.end());
    } else {
      header_word(rec, payload.size());
      rec.insert(rec.end(), payload.begin(), payload.end());
    }
    const std::size_t offset = base64 ? text_blob.size() : blob.size();
    if (base64) text_blob += b64(rec);
    else blob.insert(blob.end(), rec.begin(), rec.end());
    xml_arrays += head + " format=\"appended\" offset=\"" + std::to_string(offset) + "\"/>\n";
    return std::string();
  };
  std::vector<std::uint8_t> pts, radius, conn, off, sconn, soff;
  const float xyz[12] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
  for (float f : xyz) put(pts, &f, 4);
  for (double r : {0.5, 1.5, 2.5, 3.5}) put(radius, &r, 8);
  for (std::int32_t c : {0, 1, 2, 3}) put(conn, &c, 4);
  for (std::int32_t o : {4}) put(off, &o, 4);
  for (std::int64_t c : {0, 1, 3, 2}) put(sconn, &c, 8);
  for (std::int64_t o : {4}) put(soff, &o, 8);
  std::string xml = std::string("<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"") +
                    (big_endian ? "BigEndian" : "LittleEndian") + "\" header_type=\"" +
                    (header64 ? "UInt64" : "UInt32") + "\"" + (zlib ? " compressor=\"vtkZLibDataCompressor\"" : "") +
                    ">\n<PolyData>\n<Piece NumberOfPoints=\"4\" NumberOfVerts=\"0\" NumberOfLines=\"0\" "
                    "NumberOfStrips=\"1\" NumberOfPolys=\"1\">\n";
  xml_arrays.clear();
  add_array("<DataArray type=\"Float64\" Name=\"Radius\"", radius);
  xml += "<PointData>\n" + xml_arrays + "</PointData>\n";
  xml_arrays.clear();
  add_array("<DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\"", pts);
  xml += "<Points>\n" + xml_arrays + "</Points>\n";
  xml_arrays.clear();
  add_array("<DataArray type=\"Int64\" Name=\"connectivity\"", sconn);
  add_array("<DataArray type=\"Int64\" Name=\"offsets\"", soff);
  xml += "<Strips>\n" + xml_arrays + "</Strips>\n";
  xml_arrays.clear();
  add_array("<DataArray type=\"Int32\" Name=\"connectivity\"", conn);
  add_array("<DataArray type=\"Int32\" Name=\"offsets\"", off);
  xml += "<Polys>\n" + xml_arrays + "</Polys>\n";
  xml += "</Piece>\n</PolyData>\n<AppendedData encoding=\"" + std::string(base64 ? "base64" : "raw") + "\">\n   _";
  if (base64) blob.assign(text_blob.begin(), text_blob.end());
  return xml;
}

TEST(MeshIo, VtpAppendedRawBase64Uint64ZlibAndBigEndian) {
  const fs::path dir = test::scratch_dir();
  int n = 0;
  for (bool base64 : {false, true})
    for (bool header64 : {false, true})
      for (bool zlib : {false, true})
        for (bool big : {false, true}) {
          std::vector<std::uint8_t> blob;
          const std::string xml = appended_vtp(base64, header64, zlib, big, blob);
          std::vector<std::uint8_t> file(xml.begin(), xml.end());
          file.insert(file.end(), blob.begin(), blob.end());
          const std::string tail = "\n</AppendedData>\n</VTKFile>\n";
          file.insert(file.end(), tail.begin(), tail.end());
          const fs::path p = dir / ("a" + std::to_string(n++) + ".vtp");
          write_bytes(p, file);
          SCOPED_TRACE(p.filename().string() + (base64 ? " base64" : " raw") + (header64 ? " UInt64" : " UInt32") +
                       (zlib ? " zlib" : "") + (big ? " BE" : " LE"));
          MeshReadReport rep;
          const TriangleMesh m = read_mesh(p, {}, &rep);
          ASSERT_EQ(m.vertices.size(), 4u);
          EXPECT_EQ(m.vertices[2], Eigen::Vector3d(1, 1, 0));
          // Polygon 0-1-2-3 fans to (0,1,2),(0,2,3); strip 0,1,3,2 gives (0,1,3),(3,1,2).
          const std::vector<std::array<std::int32_t, 3>> expected = {{0, 1, 2}, {0, 2, 3}, {0, 1, 3}, {3, 1, 2}};
          EXPECT_EQ(m.faces, expected);
          ASSERT_EQ(m.vertex_arrays.size(), 1u);
          EXPECT_EQ(m.vertex_arrays[0].values, (std::vector<double>{0.5, 1.5, 2.5, 3.5}));
          // Truncating the appended block must be caught, not read past.
          std::vector<std::uint8_t> cut(file.begin(), file.begin() + static_cast<std::ptrdiff_t>(xml.size() + blob.size() / 2));
          write_bytes(dir / "cut.vtp", cut);
          expect_rejected(dir / "cut.vtp");
        }
}

// ------------------------------------------------------------------ bad input

TEST(MeshIo, RejectsBadStl) {
  const fs::path dir = test::scratch_dir();
  write_mesh(dir / "ok.stl", icosahedron());
  auto bytes = read_file_bytes(dir / "ok.stl");
  write_bytes(dir / "truncated.stl", std::vector<std::uint8_t>(bytes.begin(), bytes.end() - 30));
  expect_rejected(dir / "truncated.stl", "truncated");
  auto huge = bytes;
  const std::uint32_t big = 0xFFFFFFF0u;
  std::memcpy(huge.data() + 80, &big, 4);
  write_bytes(dir / "huge.stl", huge);
  expect_rejected(dir / "huge.stl", "truncated");
  write_bytes(dir / "tiny.stl", {1, 2, 3});
  expect_rejected(dir / "tiny.stl");
  write_text(dir / "cut_ascii.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n");
  expect_rejected(dir / "cut_ascii.stl", "truncated");
  write_text(dir / "garbage_ascii.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 zero 0\n");
  expect_rejected(dir / "garbage_ascii.stl", "line 4");
  auto nan = bytes;
  const float qnan = std::nanf("");
  std::memcpy(nan.data() + 84 + 12, &qnan, 4);
  write_bytes(dir / "nan.stl", nan);
  expect_rejected(dir / "nan.stl", "non-finite");
}

TEST(MeshIo, RejectsBadObj) {
  const fs::path dir = test::scratch_dir();
  write_text(dir / "range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  expect_rejected(dir / "range.obj", "out of range");
  write_text(dir / "neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
  expect_rejected(dir / "neg.obj", "out of range");
  write_text(dir / "zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  expect_rejected(dir / "zero.obj", "index 0");
  write_text(dir / "nan.obj", "v 0 nan 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  expect_rejected(dir / "nan.obj", "non-finite");
  write_text(dir / "short.obj", "v 0 0\n");
  expect_rejected(dir / "short.obj", "line 1");
}

TEST(MeshIo, RejectsBadPly) {
  const fs::path dir = test::scratch_dir();
  write_mesh(dir / "ok.ply", icosahedron());
  const auto bytes = read_file_bytes(dir / "ok.ply");
  write_bytes(dir / "truncated.ply", std::vector<std::uint8_t>(bytes.begin(), bytes.end() - 7));
  expect_rejected(dir / "truncated.ply", "truncated");
  write_text(dir / "noend.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  expect_rejected(dir / "noend.ply", "end_header");
  write_text(dir / "badformat.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n");
  expect_rejected(dir / "badformat.ply", "format");
  write_text(dir / "notply.ply", "plyx\n");
  expect_rejected(dir / "notply.ply");
  write_text(dir / "huge.ply",
             "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
             "property float z\nend_header\n0123456789");
  expect_rejected(dir / "huge.ply", "too small");
  write_text(dir / "range.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
  expect_rejected(dir / "range.ply", "out of range");
  write_text(dir / "biglist.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list int int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n2000000000 0 1 2\n");
  expect_rejected(dir / "biglist.ply", "list");
  write_text(dir / "noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n0\n");
  expect_rejected(dir / "noxyz.ply", "x, y and z");
}

TEST(MeshIo, RejectsBadOff) {
  const fs::path dir = test::scratch_dir();
  write_text(dir / "header.off", "OFX\n3 1 0\n");
  expect_rejected(dir / "header.off", "header");
  write_text(dir / "huge.off", "OFF\n1000000000 1 0\n0 0 0\n");
  expect_rejected(dir / "huge.off", "too small");
  write_text(dir / "range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n");
  expect_rejected(dir / "range.off", "out of range");
  write_text(dir / "truncated.off", "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  expect_rejected(dir / "truncated.off", "truncated");
  write_text(dir / "inf.off", "OFF\n3 1 0\n0 0 inf\n1 0 0\n0 1 0\n3 0 1 2\n");
  expect_rejected(dir / "inf.off", "non-finite");
}

TEST(MeshIo, RejectsBadVtp) {
  const fs::path dir = test::scratch_dir();
  write_mesh(dir / "ok.vtp", icosahedron());
  std::string text;
  {
    const auto b = read_file_bytes(dir / "ok.vtp");
    text.assign(b.begin(), b.end());
  }
  auto variant = [&](const std::string& name, const std::string& from, const std::string& to) {
    std::string t = text;
    const auto at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    t.replace(at, from.size(), to);
    write_text(dir / name, t);
    return dir / name;
  };
  expect_rejected(variant("xml.vtp", "</Points>", "</Pints>"), "XML");
  expect_rejected(variant("huge.vtp", "NumberOfPoints=\"12\"", "NumberOfPoints=\"1200000000\""));
  expect_rejected(variant("count.vtp", "NumberOfPoints=\"12\"", "NumberOfPoints=\"13\""));
  expect_rejected(variant("type.vtp", "type=\"PolyData\"", "type=\"ImageData\""), "PolyData");
  expect_rejected(variant("lz4.vtp", "header_type=\"UInt32\"", "header_type=\"UInt32\" compressor=\"vtkLZ4DataCompressor\""),
                  "LZ4");
  // Out-of-range connectivity: write an ascii file and bump one id.
  MeshWriteOptions wo;
  wo.encoding = FileEncoding::Ascii;
  write_mesh(dir / "ascii.vtp", icosahedron(), wo);
  {
    const auto b = read_file_bytes(dir / "ascii.vtp");
    text.assign(b.begin(), b.end());
  }
  const auto conn = text.find("Name=\"connectivity\"");
  const auto first = text.find('\n', conn) + 1;
  std::string t = text;
  t.replace(first, t.find(' ', t.find_first_not_of(' ', first)) - first, "          99");
  write_text(dir / "range.vtp", t);
  expect_rejected(dir / "range.vtp", "out of range");
  t = text;
  const auto pts = t.find("Name=\"Points\"");
  const auto pfirst = t.find('\n', pts) + 1;
  t.replace(pfirst, t.find(' ', t.find_first_not_of(' ', pfirst)) - pfirst, "  nan");
  write_text(dir / "nan.vtp", t);
  expect_rejected(dir / "nan.vtp", "non-finite");
  // Corrupt base64 and corrupt zlib.
  wo.encoding = FileEncoding::Binary;
  wo.vtp_zlib = true;
  write_mesh(dir / "z.vtp", icosahedron(), wo);
  {
    const auto b = read_file_bytes(dir / "z.vtp");
    text.assign(b.begin(), b.end());
  }
  t = text;
  const auto data = t.find("eJ");  // zlib stream start in base64
  ASSERT_NE(data, std::string::npos);
  t.replace(data + 4, 8, "AAAAAAAA");
  write_text(dir / "zcorrupt.vtp", t);
  expect_rejected(dir / "zcorrupt.vtp");
  t = text;
  t.replace(data, 2, "!!");
  write_text(dir / "b64.vtp", t);
  expect_rejected(dir / "b64.vtp", "base64");
}

TEST(MeshIo, UnknownExtensionAndMissingFile) {
  const fs::path dir = test::scratch_dir();
  write_text(dir / "mesh.xyz", "1 2 3\n");
  expect_rejected(dir / "mesh.xyz", "unknown mesh format");
  EXPECT_THROW(read_mesh(dir / "absent.stl"), IoError);
  EXPECT_THROW(write_mesh(dir / "out.xyz", icosahedron()), InvalidInputError);
}

TEST(MeshIo, WriterRejectsInvalidMeshesAndLeavesOldFile) {
  const fs::path p = test::scratch_dir() / "keep.ply";
  write_mesh(p, icosahedron());
  const auto before = read_file_bytes(p);
  TriangleMesh bad = icosahedron();
  bad.faces.push_back({0, 1, 99});
  EXPECT_THROW(write_mesh(p, bad), InvalidInputError);
  bad = icosahedron();
  bad.vertex_arrays[0].values.pop_back();
  EXPECT_THROW(write_mesh(p, bad), InvalidInputError);
  bad = icosahedron();
  bad.vertices[3].x() = std::nan("");
  EXPECT_THROW(write_mesh(p, bad), InvalidInputError);
  EXPECT_EQ(read_file_bytes(p), before);
}

// ------------------------------------------------------------------ real data

struct RealMesh {
  const char* file;
  std::size_t face_records;    // as documented in shared/data/README.md
  std::size_t quads;           // faces with 4 corners, fan-split into 2 triangles
  std::size_t boundary_loops;  // 0: closed
};

TEST(MeshIoRealData, SharedMeshesHaveTheirDocumentedTopology) {
  // The stEVE OBJ has 3,583 face records of which one is a quad: 3,584 triangles.
  const RealMesh cases[] = {{"vmtk-aorta/aorta-surface.stl", 12932, 0, 0},
                            {"vmtk-aorta/aorta-surface-open-ends.stl", 11887, 0, 3},
                            {"steve-arch/vessel_architecture_collision.obj", 3583, 1, 0},
                            {"beamadapter/carotids.stl", 2289, 0, 3},
                            {"beamadapter/phantom.obj", 6392, 0, 8}};
  int found = 0;
  for (const auto& c : cases) {
    const fs::path p = test::shared_file(c.file);
    if (p.empty()) continue;
    ++found;
    MeshReadReport rep;
    const TriangleMesh m = read_mesh(p, {}, &rep);
    const MeshTopology t = analyze_topology(m);
    const Box3 box = bounding_box(m);
    std::printf("%-46s %-6s V=%zu F=%zu E=%zu boundary_edges=%zu loops=%zu components=%zu non-manifold=%zu "
                "polygons_split=%zu degenerate_skipped=%zu euler=%ld extent=%.1fx%.1fx%.1f mm\n",
                c.file, rep.variant.c_str(), t.vertex_count, t.face_count, t.edge_count, t.boundary_edges,
                t.boundary_loops, t.components, t.non_manifold_edges, rep.polygons_triangulated, rep.degenerate_faces_skipped,
                t.euler_characteristic,
                box.extent().x(), box.extent().y(), box.extent().z());
    EXPECT_EQ(rep.polygons_triangulated, c.quads) << c.file;
    EXPECT_EQ(m.faces.size(), c.face_records + c.quads) << c.file;
    EXPECT_EQ(rep.degenerate_faces_skipped, 0u) << c.file;
    EXPECT_EQ(t.boundary_loops, c.boundary_loops) << c.file;
    EXPECT_EQ(t.watertight(), c.boundary_loops == 0) << c.file;
  }
  if (found == 0) GTEST_SKIP() << "shared data absent: " << test::shared_data_dir();
}

TEST(MeshIoRealData, AortaSurfaceSurvivesEveryFormat) {
  GWSIM_REQUIRE_SHARED(src, "vmtk-aorta/aorta-surface.stl");
  const TriangleMesh m = read_mesh(src);
  const double volume = enclosed_volume(m);
  EXPECT_NEAR(std::abs(volume), 13184.0, 0.02 * 13184.0);  // README: about 13,184 mm^3
  for (const char* ext : {"stl", "obj", "ply", "off", "vtp"}) {
    const fs::path p = test::scratch_dir() / (std::string("aorta.") + ext);
    write_mesh(p, m);
    const TriangleMesh back = read_mesh(p);
    EXPECT_EQ(back.faces, m.faces) << ext;
    EXPECT_EQ(back.vertices, m.vertices) << ext;  // STL positions are floats already
  }
}

}  // namespace
}  // namespace gwsim::geometry
