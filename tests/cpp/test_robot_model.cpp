// RobotModel refuses a model that cannot be simulated: M(q) singular to working precision at a
// probe configuration (a massless link between coaxial joints, a joint that carries no mass).
// The message names the joints whose columns are dependent and the massless links at fault.
#include "safereflex/model/robot_model.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "safereflex/dynamics/dynamics.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

const char* kLink = R"(<link name="%s"><inertial><origin xyz="0.1 0 0.1"/><mass value="1.0"/>
  <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>)";

std::string link(const std::string& name, bool massive) {
  if (!massive) return "<link name=\"" + name + "\"/>";
  std::string s = kLink;
  return s.replace(s.find("%s"), 2, name);
}

std::string joint(const std::string& name, const std::string& parent, const std::string& child,
                  const std::string& axis, const std::string& xyz = "0 0 0.2", const std::string& type = "revolute",
                  const std::string& limits = "lower=\"-1\" upper=\"1\"") {
  return "<joint name=\"" + name + "\" type=\"" + type + "\"><parent link=\"" + parent + "\"/><child link=\"" + child +
         "\"/><origin xyz=\"" + xyz + "\"/><axis xyz=\"" + axis + "\"/><limit " + limits +
         " effort=\"10\" velocity=\"1\"/></joint>";
}

std::string robot(const std::string& body) { return "<robot name=\"r\"><link name=\"base\"/>" + body + "</robot>"; }

// The message of the std::invalid_argument that loading `xml` throws ("" when it loads).
std::string refusal(const std::string& xml, const std::string& tip) {
  try {
    (void)RobotModel::from_urdf_string(xml, "base", tip);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(ModelLoad, RefusesAMasslessLinkBetweenCoaxialJoints) {
  // issue 19: link 'a' has no <inertial>; j1 and j2 turn about the same line, so M's columns 1, 2
  // are equal at every q (forward dynamics gave 1e17 rad/s^2)
  const std::string xml = robot(link("a", false) + link("b", true) + joint("j1", "base", "a", "0 0 1") +
                                joint("j2", "a", "b", "0 0 1"));
  const std::string msg = refusal(xml, "b");
  EXPECT_NE(msg.find("<string>: model 'r' cannot be simulated: M(q) is singular"), std::string::npos) << msg;
  EXPECT_NE(msg.find("joints 'j1', 'j2' have dependent columns"), std::string::npos) << msg;
  EXPECT_NE(msg.find("link(s) 'a' between them have no mass"), std::string::npos) << msg;
  // the same two joints with an off-axis mass on 'a' are a fine model
  const std::string fixed = robot(link("a", true) + link("b", true) + joint("j1", "base", "a", "0 0 1") +
                                  joint("j2", "a", "b", "0 0 1"));
  EXPECT_EQ(refusal(fixed, "b"), "");
}

TEST(ModelLoad, RefusesAJointThatMovesNoMass) {
  // the tip link has no inertial: j2 (revolute) or j2 (prismatic) carries nothing
  for (const char* type : {"revolute", "prismatic"}) {
    const std::string xml = robot(link("a", true) + link("b", false) + joint("j1", "base", "a", "0 0 1") +
                                  joint("j2", "a", "b", "0 1 0", "0 0 0.2", type));
    const std::string msg = refusal(xml, "b");
    EXPECT_NE(msg.find("joint 'j2' moves no inertia; link(s) 'b' that it carries have no mass"), std::string::npos)
        << type << ": " << msg;
  }
}

TEST(ModelLoad, RefusesAxesThatAlignAtTheHomePosture) {
  // j3 lines up with j1 when q2 = 0 (the middle of j2's range), and links a, b are massless:
  // only c moves, and (1, 0, -1) leaves it still. M is singular at q2 = 0 only.
  const std::string xml = robot(link("a", false) + link("b", false) + link("c", true) +
                                joint("j1", "base", "a", "0 0 1") + joint("j2", "a", "b", "0 1 0") +
                                joint("j3", "b", "c", "0 0 1"));
  const std::string msg = refusal(xml, "c");
  EXPECT_NE(msg.find("joints 'j1', 'j3' have dependent columns"), std::string::npos) << msg;
  EXPECT_NE(msg.find("q = (0, 0, 0)"), std::string::npos) << msg;
}

TEST(ModelLoad, EveryShippedAndTestModelLoads) {
  // the check must not refuse a real arm: each sits decades above the floor
  for (const auto& m : testing::all_test_models()) EXPECT_GT(m.model->dof(), 0) << m.name;
}

}  // namespace
}  // namespace safereflex
