// ConfigError (config_error.hpp): every validate() reports the path of the rejected field and the
// joint index as data, nested validate() calls put their parent's name in front, the message
// starts with the same path, and the error is still a std::invalid_argument.
#include "safereflex/config_error.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "safereflex/rt/elastic_pipeline.hpp"
#include "safereflex/rt/rigid_pipeline.hpp"
#include "safereflex/sim/simulation.hpp"
#include "test_helpers.hpp"

namespace safereflex {
namespace {

struct Caught {
  std::string field;
  int index = -2;
  std::string what;
};

// The ConfigError `f` throws, or field "(none)" if it throws nothing; any other exception fails.
Caught caught(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return {e.field(), e.index(), e.what()};
  }
  return {"(none)", -2, ""};
}

bool starts_with(const std::string& s, const std::string& head) { return s.compare(0, head.size(), head) == 0; }

// "detection.r_low" + 2 -> "detection.r_low[2]": how the message names the field it carries.
std::string path(const Caught& c) { return c.field + (c.index >= 0 ? "[" + std::to_string(c.index) + "]" : ""); }

struct Case {
  const char* field;
  int index;
  std::function<void(RigidPipelineConfig&)> spoil;
};

TEST(ConfigError, RigidPipelineNamesEveryFieldWithItsParent) {
  const auto model = testing::builtin("lwr3");
  const Case cases[] = {
      {"dt", -1, [](RigidPipelineConfig& c) { c.dt = 0.0; }},
      {"K_I", 3, [](RigidPipelineConfig& c) { c.K_I[3] = -1.0; }},
      {"K_I", -1, [](RigidPipelineConfig& c) { c.K_I.resize(6); }},  // a wrong size has no joint
      {"k_D", -1, [](RigidPipelineConfig& c) { c.k_D = NAN; }},
      {"detection.r_low", 2, [](RigidPipelineConfig& c) { c.detection.r_low[2] = -1.0; }},
      {"detection.r_norm_low", -1, [](RigidPipelineConfig& c) { c.detection.r_norm_low = 0.0; }},
      {"detection.min_samples", -1, [](RigidPipelineConfig& c) { c.detection.min_samples = 0; }},
      {"detection.release_fraction", -1, [](RigidPipelineConfig& c) { c.detection.release_fraction = 1.5; }},
      {"detection.model_uncertainty", -1, [](RigidPipelineConfig& c) { c.detection.model_uncertainty = 1.0; }},
      {"detection.k_qd", 6, [](RigidPipelineConfig& c) { c.detection.k_qd = Eigen::VectorXd::Zero(7), c.detection.k_qd[6] = -1; }},
      {"supervisor.r_stop", -1, [](RigidPipelineConfig& c) { c.supervisor.r_stop = 1e6; }},  // above r_low
      {"supervisor.qd_stop", -1, [](RigidPipelineConfig& c) { c.supervisor.qd_stop = -1.0; }},
      {"supervisor.event_capacity", -1, [](RigidPipelineConfig& c) { c.supervisor.event_capacity = 0; }},
      {"tau_dissipation", 5, [&](RigidPipelineConfig& c) { c.tau_dissipation[5] = 2.0 * model->tau_max()[5]; }},
      {"D_reflex", 0, [](RigidPipelineConfig& c) { c.D_reflex[0] = -0.5; }},
      {"tau_rate_max", 1, [](RigidPipelineConfig& c) { c.tau_rate_max[1] = 0.0; }},
      {"input.max_sample_gap", -1, [](RigidPipelineConfig& c) { c.input.max_sample_gap = 0; }},
      {"input.max_speed_factor", -1, [](RigidPipelineConfig& c) { c.input.max_speed_factor = 0.5; }},
      {"input.max_deadline_misses", -1, [](RigidPipelineConfig& c) { c.input.max_deadline_misses = -1; }},
  };
  for (const Case& k : cases) {
    SCOPED_TRACE(k.field);
    RigidPipelineConfig c = RigidPipelineConfig::defaults(*model);
    k.spoil(c);
    const Caught e = caught([&] { c.validate(*model); });
    EXPECT_EQ(e.field, k.field);
    EXPECT_EQ(e.index, k.index);
    EXPECT_TRUE(starts_with(e.what, path(e))) << e.what;  // the message names the same path first
    // the constructor reports the same, and it is a std::invalid_argument to code that knows no more
    try {
      RigidPipeline p(model, c);
      ADD_FAILURE() << "no error";
    } catch (const std::invalid_argument& base) {
      EXPECT_EQ(std::string(base.what()), e.what);
    }
  }
}

TEST(ConfigError, ElasticGainsAndTheSimulationNestTheirMembers) {
  const auto model = testing::builtin("lwr3");
  const SimulationConfig good = SimulationConfig::defaults(*model);
  const auto check = [&](const char* field, int index, const std::function<void(SimulationConfig&)>& spoil) {
    SCOPED_TRACE(field);
    SimulationConfig c = good;
    spoil(c);
    const Caught e = caught([&] { c.validate(*model); });
    EXPECT_EQ(e.field, field);
    EXPECT_EQ(e.index, index);
    return e;
  };
  check("pipeline.K_I", 4, [](SimulationConfig& c) { c.pipeline.K_I[4] = 0.0; });
  check("pipeline.detection.r_low", 1, [](SimulationConfig& c) { c.pipeline.detection.r_low[1] = NAN; });
  check("pipeline.supervisor.r_stop", -1, [](SimulationConfig& c) { c.pipeline.supervisor.r_stop = 0.0; });
  check("pipeline.reaction_delay_ticks", -1, [](SimulationConfig& c) { c.pipeline.reaction_delay_ticks = -1; });
  check("pipeline.input.max_sample_gap", -1, [](SimulationConfig& c) { c.pipeline.input.max_sample_gap = 2; });
  // ElasticGains' messages name the joint first: the message stays, the field has the path
  const Caught b = check("pipeline.gains.B_theta", 2, [&](SimulationConfig& c) { c.pipeline.gains.B_theta[2] = model->drive().B[2]; });
  EXPECT_TRUE(starts_with(b.what, "ElasticGains: joint 'lwr3_joint_3' (index 2): B_theta = ")) << b.what;
  check("pipeline.hold_gains.D_theta", 1, [](SimulationConfig& c) { c.pipeline.hold_gains.D_theta[1] = -1.0; });
  check("pipeline.gains.D_s", 6, [](SimulationConfig& c) { c.pipeline.gains.D_s[6] *= 100.0; });  // passivity
  check("theta_fin", 3, [](SimulationConfig& c) { c.theta_fin[3] = NAN; });
  check("cruise_speed", -1, [](SimulationConfig& c) { c.cruise_speed = 0.0; });
  check("record_every", -1, [](SimulationConfig& c) { c.record_every = 0; });
  check("sensors.torque_bias", 1, [](SimulationConfig& c) { c.sensors.torque_bias = Eigen::VectorXd::Zero(7), c.sensors.torque_bias[1] = INFINITY; });
  check("sensors.delay_ticks", -1, [](SimulationConfig& c) { c.sensors.delay_ticks = -3; });
  check("contacts[1].radius", -1, [](SimulationConfig& c) {
    c.contacts = {ContactSpec::push(Eigen::Vector3d(1, 0, 0), 0.1, 0.2), ContactSpec::balloon(Eigen::Vector3d::Zero(), -0.1)};
  });
  const Caught t = check("contacts[0].t1", -1, [](SimulationConfig& c) { c.contacts = {ContactSpec::push(Eigen::Vector3d(1, 0, 0), 0.5, 0.4)}; });
  EXPECT_TRUE(starts_with(t.what, "contacts[0].t0, t1 = 0.5, 0.4 s")) << t.what;
  // the detector alone: relative to its own config, as before
  DetectionConfig d = good.pipeline.detection;
  d.r_low[2] = -1.0;
  const Caught alone = caught([&] { d.validate(7); });
  EXPECT_EQ(alone.field, "r_low");
  EXPECT_EQ(alone.what, "r_low[2] = -1: expected finite and > 0 [N m]");
}

TEST(ConfigError, WithinPrefixesOnlyAMessageThatLeadsWithTheField) {
  const ConfigError leads("r_low", 2, "r_low[2] = -1: expected > 0");
  const ConfigError up = leads.within("detection").within("pipeline");
  EXPECT_EQ(up.field(), "pipeline.detection.r_low");
  EXPECT_EQ(up.index(), 2);
  EXPECT_STREQ(up.what(), "pipeline.detection.r_low[2] = -1: expected > 0");
  // a longer name that merely starts like the field is not the field
  const ConfigError other("r_low", "r_low_fraction = 2: expected in (0, 1]");
  EXPECT_STREQ(other.within("detection").what(), "r_low_fraction = 2: expected in (0, 1]");
  EXPECT_EQ(other.within("detection").field(), "detection.r_low");
}

}  // namespace
}  // namespace safereflex
