// Collision geometry: sampled points lie on the surface with outward normals, the union keeps
// only the outer surface, STL meshes read through Assimp agree with the same primitive, and
// URDF <collision> elements arrive on the right body in its link frame.
#include "safereflex/model/collision_geometry.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include "test_helpers.hpp"

namespace safereflex {
namespace {

constexpr double kPi = 3.14159265358979323846;

CollisionShape shape(CollisionShape::Kind kind, Eigen::Vector3d size, Eigen::Vector3d p = Eigen::Vector3d::Zero(),
                     Eigen::Matrix3d R = Eigen::Matrix3d::Identity()) {
  CollisionShape s;
  s.kind = kind;
  s.size = size;
  s.p = p;
  s.R = R;
  s.source_link = "test";
  return s;
}

// Every sample lies on its shape (its projection is itself), its normal is unit and outward
// (a step out leaves the shape, a step in enters it), and the count matches area / spacing^2.
void expect_on_surface(const CollisionShape& s, double area, double spacing) {
  const SurfaceSamples out = sample_surface({s}, spacing);
  ASSERT_GT(out.size(), 0);
  const double expected = area / (spacing * spacing);
  EXPECT_GT(out.size(), 0.7 * expected) << to_string(s.kind);
  EXPECT_LT(out.size(), 1.6 * expected + 20) << to_string(s.kind);
  for (int k = 0; k < out.size(); ++k) {
    const Eigen::Vector3d p = out.points.col(k), n = out.normals.col(k);
    Eigen::Vector3d y, m;
    project_to_surface(s, p, y, m);
    ASSERT_LT((y - p).norm(), 1e-12) << to_string(s.kind) << " point " << k;
    ASSERT_NEAR(n.norm(), 1.0, 1e-12);
    ASSERT_LT((m - n).norm(), 1e-9) << to_string(s.kind) << " normal " << k;
    ASSERT_FALSE(inside(s, p + 1e-4 * n)) << to_string(s.kind) << " point " << k;
    ASSERT_TRUE(inside(s, p - 1e-4 * n)) << to_string(s.kind) << " point " << k;
  }
}

const Eigen::Matrix3d kTilt = (Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 3).normalized())).toRotationMatrix();

TEST(CollisionGeometry, SamplesLieOnEachPrimitiveWithOutwardNormals) {
  const Eigen::Vector3d p(0.1, -0.2, 0.3);
  expect_on_surface(shape(CollisionShape::Kind::sphere, {0.07, 0, 0}, p, kTilt), 4 * kPi * 0.07 * 0.07, 0.01);
  expect_on_surface(shape(CollisionShape::Kind::cylinder, {0.05, 0.2, 0}, p, kTilt),
                    2 * kPi * 0.05 * 0.2 + 2 * kPi * 0.05 * 0.05, 0.01);
  expect_on_surface(shape(CollisionShape::Kind::box, {0.1, 0.2, 0.05}, p, kTilt),
                    2 * (0.1 * 0.2 + 0.2 * 0.05 + 0.1 * 0.05), 0.01);
}

TEST(CollisionGeometry, AUnionKeepsOnlyItsOuterSurface) {
  // a capsule: cylinder and two end spheres; no sample may lie inside another part
  const std::vector<CollisionShape> capsule = {
      shape(CollisionShape::Kind::cylinder, {0.06, 0.2, 0}),
      shape(CollisionShape::Kind::sphere, {0.06, 0, 0}, {0, 0, -0.1}),
      shape(CollisionShape::Kind::sphere, {0.06, 0, 0}, {0, 0, 0.1}),
      shape(CollisionShape::Kind::sphere, {0.03, 0, 0}, {0, 0, 0.02}),  // wholly inside: leaves nothing
  };
  const SurfaceSamples s = sample_surface(capsule, 0.01);
  int per_shape[4] = {0, 0, 0, 0};
  for (int k = 0; k < s.size(); ++k) {
    ++per_shape[s.shape[k]];
    for (const CollisionShape& c : capsule) ASSERT_FALSE(inside(c, s.points.col(k), 1e-9));
    // on the capsule's surface: distance from the axis segment is the radius
    const Eigen::Vector3d x = s.points.col(k);
    const Eigen::Vector3d on_axis(0, 0, std::clamp(x.z(), -0.1, 0.1));
    ASSERT_NEAR((x - on_axis).norm(), 0.06, 1e-9);
  }
  EXPECT_GT(per_shape[0], 0);
  EXPECT_GT(per_shape[1], 0);
  EXPECT_EQ(per_shape[3], 0);
  // the caps of the cylinder are inside the spheres: only its side is left
  for (int k = 0; k < s.size(); ++k)
    if (s.shape[k] == 0) ASSERT_NEAR(s.normals.col(k).z(), 0.0, 1e-12);
}

TEST(CollisionGeometry, SamplingIsDeterministicAndRefusesABadSpacing) {
  const std::vector<CollisionShape> s = {shape(CollisionShape::Kind::box, {0.1, 0.1, 0.1})};
  EXPECT_EQ(sample_surface(s, 0.02).points, sample_surface(s, 0.02).points);
  EXPECT_THROW(sample_surface(s, 0.0), std::invalid_argument);
  EXPECT_THROW(sample_surface(s, std::nan("")), std::invalid_argument);
  EXPECT_THROW(sample_surface({shape(CollisionShape::Kind::sphere, {-1, 0, 0})}, 0.01), std::invalid_argument);
}

// A shape far too large for the spacing (a URDF in millimetres read as metres; the fuzzer's
// 600 m sphere, whose point count overflowed an int) is refused, naming it, before any point is
// made; so is a box whose count along one edge alone would overflow, though its area is small.
TEST(CollisionGeometry, AShapeTooLargeToSampleIsRefused) {
  const auto refused = [](const CollisionShape& s, const std::string& what) {
    try {
      sample_surface({s}, 0.02);
      ADD_FAILURE() << what << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("check the URDF's sizes and scale"), std::string::npos) << e.what();
    }
  };
  refused(shape(CollisionShape::Kind::sphere, {600.5, 0, 0}), "a 600 m sphere");
  refused(shape(CollisionShape::Kind::box, {1e9, 1e-12, 1e-12}), "a 1e9 m needle");
  refused(shape(CollisionShape::Kind::cylinder, {0.05, 1e8, 0}), "a 1e8 m cylinder");
  // a hair: its area is nothing, but every ring of the side takes 8 points (4e6 in all)
  refused(shape(CollisionShape::Kind::cylinder, {1e-9, 1e4, 0}), "a 10 km hair");
  // the largest that passes: about 1e6 points; two of them (2e6 points, each tested against both
  // shapes: 4e6) too; twenty small ones whose points times shapes exceed 1e7 do not
  EXPECT_GT(sample_surface({shape(CollisionShape::Kind::sphere, {5.0, 0, 0})}, 0.02).size(), 700000);
  std::vector<CollisionShape> many(20, shape(CollisionShape::Kind::sphere, {1.0, 0, 0}));  // 31416 points each
  try {
    sample_surface(many, 0.02);
    ADD_FAILURE() << "20 one-metre spheres accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("tested against every shape"), std::string::npos) << e.what();
  }
}

// A binary STL of the box [-a/2, a/2] x [-b/2, b/2] x [-c/2, c/2], outward winding.
void write_box_stl(const std::string& path, double a, double b, double c) {
  const float h[3] = {static_cast<float>(a / 2), static_cast<float>(b / 2), static_cast<float>(c / 2)};
  std::vector<std::array<Eigen::Vector3f, 3>> tris;
  for (int axis = 0; axis < 3; ++axis)
    for (const float side : {-1.0f, 1.0f}) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      Eigen::Vector3f corner[4];
      const float su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
      for (int k = 0; k < 4; ++k) {
        corner[k][axis] = side * h[axis];
        corner[k][u] = su[k] * h[u];
        corner[k][v] = sv[k] * h[v];
      }
      // (u, v, axis) is right-handed: counter-clockwise in (u, v) faces +axis
      if (side > 0) {
        tris.push_back({corner[0], corner[1], corner[2]});
        tris.push_back({corner[0], corner[2], corner[3]});
      } else {
        tris.push_back({corner[0], corner[2], corner[1]});
        tris.push_back({corner[0], corner[3], corner[2]});
      }
    }
  std::ofstream f(path, std::ios::binary);
  char header[80] = "safereflex test box";
  f.write(header, 80);
  const uint32_t count = static_cast<uint32_t>(tris.size());
  f.write(reinterpret_cast<const char*>(&count), 4);
  for (const auto& t : tris) {
    const Eigen::Vector3f n = (t[1] - t[0]).cross(t[2] - t[0]).normalized();
    f.write(reinterpret_cast<const char*>(n.data()), 12);
    for (const auto& v : t) f.write(reinterpret_cast<const char*>(v.data()), 12);
    const uint16_t attr = 0;
    f.write(reinterpret_cast<const char*>(&attr), 2);
  }
}

std::string temp_dir() {
  const auto d = std::filesystem::temp_directory_path() / ("safereflex_geometry_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d / "meshes");
  return d.string();
}

TEST(CollisionGeometry, AnStlMeshAgreesWithTheSamePrimitive) {
  const std::string path = temp_dir() + "/meshes/box.stl";
  write_box_stl(path, 0.1, 0.2, 0.05);
  const CollisionShape mesh = read_mesh(path, {1.0, 1.0, 1.0});
  ASSERT_EQ(mesh.triangles.cols(), 12);
  const CollisionShape box = shape(CollisionShape::Kind::box, {0.1, 0.2, 0.05});
  const SurfaceSamples s = sample_surface({mesh}, 0.01);
  EXPECT_NEAR(s.size(), 2 * (0.1 * 0.2 + 0.2 * 0.05 + 0.1 * 0.05) / 1e-4, 2);
  for (int k = 0; k < s.size(); ++k) {
    Eigen::Vector3d y, n;
    project_to_surface(box, s.points.col(k), y, n);  // on the box, with the box's normal
    ASSERT_LT((y - s.points.col(k)).norm(), 1e-6);
    ASSERT_LT((n - s.normals.col(k)).norm(), 1e-6);
  }
  // inside (ray parity) and projection agree with the box
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d x(u(rng), u(rng), u(rng));
    ASSERT_EQ(inside(mesh, x), inside(box, x)) << x.transpose();
    Eigen::Vector3d ym, nm, yb, nb;
    project_to_surface(mesh, x, ym, nm);
    project_to_surface(box, x, yb, nb);
    ASSERT_NEAR((ym - x).norm(), (yb - x).norm(), 1e-6) << x.transpose();
  }
  // the URDF scale applies per axis
  const CollisionShape scaled = read_mesh(path, {2.0, 1.0, 0.5});
  EXPECT_NEAR(scaled.vertices.row(0).maxCoeff(), 0.1, 1e-7);
  EXPECT_NEAR(scaled.vertices.row(2).maxCoeff(), 0.0125, 1e-7);
  EXPECT_THROW(read_mesh(temp_dir() + "/meshes/none.stl", {1, 1, 1}), std::invalid_argument);
}

// A 2-joint URDF: link a carries a cylinder, link b a sphere and, through a fixed joint, a
// tool link with a box and a mesh (relative path); the base's geometry belongs to no body.
TEST(CollisionGeometry, UrdfCollisionElementsArriveOnTheirBodyInItsLinkFrame) {
  const std::string dir = temp_dir();
  write_box_stl(dir + "/meshes/box.stl", 0.02, 0.02, 0.02);
  const std::string urdf = dir + "/two.urdf";
  std::ofstream(urdf) << R"(<robot name="two">
  <link name="base"><collision><geometry><box size="0.3 0.3 0.1"/></geometry></collision></link>
  <link name="a"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.2"/></geometry></collision></link>
  <link name="b"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><origin xyz="0 0 0.15"/><geometry><sphere radius="0.03"/></geometry></collision></link>
  <link name="tool"><collision><origin xyz="0.01 0 0"/><geometry><box size="0.02 0.04 0.06"/></geometry></collision>
    <collision><origin xyz="0 0.05 0"/><geometry><mesh filename="meshes/box.stl" scale="1 1 1"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
  <joint name="fix" type="fixed"><parent link="b"/><child link="tool"/><origin xyz="0 0 0.3" rpy="0 1.5707963267948966 0"/></joint>
</robot>)";
  const RobotModel m = RobotModel::from_urdf(urdf, "base", "tool");
  ASSERT_EQ(m.collision(0).size(), 1u);
  ASSERT_EQ(m.collision(1).size(), 3u);
  EXPECT_EQ(m.collision(0)[0].kind, CollisionShape::Kind::cylinder);
  EXPECT_EQ(m.collision(1)[1].source_link, "tool");
  // the tool's box: origin (0.01, 0, 0) in the tool frame, which is (0, 0, 0.3) + Ry(90 deg) in b's frame
  const Eigen::Matrix3d Ry = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  EXPECT_LT((m.collision(1)[1].p - (Eigen::Vector3d(0, 0, 0.3) + Ry * Eigen::Vector3d(0.01, 0, 0))).norm(), 1e-12);
  EXPECT_LT((m.collision(1)[1].R - Ry).norm(), 1e-12);
  EXPECT_EQ(m.collision(1)[2].kind, CollisionShape::Kind::mesh);
  EXPECT_EQ(m.surface_spacing(), RobotModel::kDefaultSurfaceSpacing);
  EXPECT_GT(m.surface(0).size(), 0);
  // a finer spacing samples more
  EXPECT_GT(m.with_surface_spacing(0.005).surface(1).size(), 4 * m.surface(1).size());
  // a missing mesh names the link and the file
  std::ofstream(dir + "/bad.urdf") << R"(<robot name="bad">
  <link name="base"/><link name="a"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><geometry><mesh filename="package://nowhere/x.stl"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="1"/></joint>
</robot>)";
  try {
    (void)RobotModel::from_urdf(dir + "/bad.urdf", "base", "a");
    ADD_FAILURE() << "a missing mesh was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("link 'a'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("package://nowhere/x.stl"), std::string::npos) << e.what();
  }
}

TEST(CollisionGeometry, TheBuiltInArmAndThePandaHaveAnEnvelopeOnEveryBody) {
  const auto lwr3 = testing::builtin("lwr3");
  const RobotModel panda = RobotModel::from_urdf(testing::robot_urdf("panda"), "panda_link0", "panda_link8");
  for (const RobotModel* m : {lwr3.get(), &panda})
    for (int i = 0; i < m->dof(); ++i) EXPECT_GT(m->surface(i).size(), 20) << m->name() << " body " << i;
  // the Panda's flange disc (panda_link8) merges into body 6 through the fixed panda_joint8
  EXPECT_EQ(panda.collision(6).back().source_link, "panda_link8");
}

}  // namespace
}  // namespace safereflex
