// Shared test fixtures: model paths, random states, relative errors.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <initializer_list>
#include <memory>
#include <random>
#include <string>

#include "safereflex/model/builtin_models.hpp"
#include "safereflex/model/robot_model.hpp"

namespace safereflex::testing {

inline std::string model_dir() { return SAFEREFLEX_MODEL_SOURCE_DIR; }
inline std::string robot_urdf(const std::string& name) {
  return std::string(SAFEREFLEX_TEST_DATA_DIR) + "/robots/" + name + ".urdf";
}
inline std::shared_ptr<const RobotModel> builtin(const std::string& name) {
  return std::make_shared<const RobotModel>(builtin_model(name, model_dir()));
}

// A chain that takes every general route of Dynamics' pose pass: joint axes off the
// coordinate axes, origin rotations that are not signed permutations, a prismatic joint,
// and one axis-aligned joint behind a signed permutation (-y after a quarter turn about z).
inline const char* kObliqueChainUrdf = R"(<robot name="oblique_4">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.05 0.02 0.2" rpy="0 0 0"/><mass value="3.0"/>
    <inertia ixx="0.05" ixy="0.004" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 -0.03 0.01" rpy="0.1 0.2 0.3"/><mass value="2.0"/>
    <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.03" iyz="-0.002" izz="0.03"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.0 0.01 0.1" rpy="0 0 0"/><mass value="1.5"/>
    <inertia ixx="0.02" ixy="0" ixz="0.001" iyy="0.02" iyz="0" izz="0.005"/></inertial></link>
  <link name="l4"><inertial><origin xyz="0.03 0.0 0.05" rpy="0 0 0"/><mass value="0.8"/>
    <inertia ixx="0.004" ixy="0.0005" ixz="0" iyy="0.003" iyz="0.0002" izz="0.002"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0.3 -0.2 0.5"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2.9" upper="2.9" effort="100" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.4" rpy="0 0 1.5707963267948966"/><axis xyz="0 -1 0"/>
    <limit lower="-2.0" upper="2.0" effort="80" velocity="2"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0" rpy="-0.4 0.1 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.2" effort="200" velocity="0.5"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0 0.02 0.2" rpy="0 0 0"/><axis xyz="0.5773502691896258 0.5773502691896258 0.5773502691896258"/>
    <limit lower="-2.9" upper="2.9" effort="30" velocity="3"/></joint>
</robot>)";

// A payload for the tests (RobotModel::with_payload): 1.5 kg off the tip link's axes, with an
// inertia about its centre of mass whose principal axes are not the link's.
inline constexpr double kTestPayloadMass = 1.5;                                   // [kg]
inline Eigen::Vector3d test_payload_com() { return Eigen::Vector3d(0.02, -0.03, 0.08); }  // tip link frame [m]
inline Eigen::Matrix3d test_payload_inertia() {                                    // about the COM [kg m^2]
  Eigen::Matrix3d I;
  I << 0.006, 0.0008, -0.0005, 0.0008, 0.004, 0.0003, -0.0005, 0.0003, 0.003;
  return I;
}
inline RobotModel with_test_payload(const RobotModel& m) {
  return m.with_payload(kTestPayloadMass, test_payload_com(), test_payload_inertia());
}

// The robots every dynamics test runs on: the built-ins, three real arms (tests/data/robots),
// the oblique chain above and the Panda carrying the test payload.
struct NamedModel {
  std::string name;
  std::shared_ptr<const RobotModel> model;
};
inline std::vector<NamedModel> all_test_models() {
  std::vector<NamedModel> out;
  for (const std::string& n : builtin_model_names()) out.push_back({n, builtin(n)});
  const std::pair<const char*, std::pair<const char*, const char*>> real[] = {
      {"panda", {"panda_link0", "panda_link8"}},
      {"ur5", {"base_link", "tool0"}},
      {"xarm7", {"link_base", "link7"}}};
  for (const auto& [n, links] : real)
    out.push_back({n, std::make_shared<const RobotModel>(
                          RobotModel::from_urdf(robot_urdf(n), links.first, links.second))});
  out.push_back({"oblique_4", std::make_shared<const RobotModel>(
                                  RobotModel::from_urdf_string(kObliqueChainUrdf, "base", "l4"))});
  for (std::size_t k = 0, size = out.size(); k < size; ++k)
    if (out[k].name == "panda") out.push_back({"panda_payload", std::make_shared<const RobotModel>(with_test_payload(*out[k].model))});
  return out;
}

// Uniform random vector in [-scale, scale]^n (a fixed seed per test keeps runs repeatable).
inline Eigen::VectorXd random_vector(std::mt19937& rng, int n, double scale) {
  std::uniform_real_distribution<double> u(-scale, scale);
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = u(rng);
  return v;
}

// A vector given in degrees, in radians (postures as the paper writes them).
inline Eigen::VectorXd deg(std::initializer_list<double> v) {
  Eigen::VectorXd x(static_cast<Eigen::Index>(v.size()));
  int i = 0;
  for (double d : v) x[i++] = d * M_PI / 180.0;
  return x;
}

// ||a - b|| / max(||b||, floor): the relative error used throughout the tests.
inline double rel_err(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double floor = 1e-9) {
  return (a - b).norm() / std::max(b.norm(), floor);
}

}  // namespace safereflex::testing
