// ConfigError: a configuration value rejected by a validate() / check() call, with the path of
// the offending field as data beside the message.
//
// Every construction-time check of a configuration struct (DetectionConfig, SupervisorConfig,
// InputMonitorConfig, ElasticGains, ContactSpec, SensorConfig, SimulationConfig, the pipeline
// configurations) throws a ConfigError. It is a std::invalid_argument, so code that catches
// that keeps working; code that wants to point at the field reads field() and index() instead
// of parsing what().
//
//   field()  the member's path in the struct that was validated, dotted like the C++ members:
//            "K_I", "detection.r_low", "supervisor.r_stop", "pipeline.gains.B_theta",
//            "contacts[1].radius". A nested validate() rethrows its children's errors under its
//            own name (SimulationConfig -> "pipeline." -> "detection." -> "r_low").
//   index()  the entry of a per-joint vector at fault (0-based), or -1 (a scalar, or a vector
//            of the wrong size).
//   what()   the message: by convention it starts with the field path, e.g.
//            "detection.r_low[2] = -1: expected finite and > 0 [N m]"; nesting puts the parent's
//            name in front. A message that does not start with the path (one that names the
//            joint first, as ElasticGains::validate does) is kept as it is; field() still has the
//            full path.
//
// Not real-time: thrown at construction only (the tick never throws).
#pragma once

#include <stdexcept>
#include <string>

namespace safereflex {

class ConfigError : public std::invalid_argument {
 public:
  ConfigError(std::string field, std::string message) : ConfigError(std::move(field), -1, std::move(message)) {}
  ConfigError(std::string field, int index, std::string message);

  const std::string& field() const noexcept { return field_; }
  int index() const noexcept { return index_; }

  // The same error one level up: field "r_low" in parent "detection" becomes "detection.r_low",
  // and the message's leading path likewise.
  ConfigError within(const std::string& parent) const;

 private:
  std::string field_;
  int index_;
};

}  // namespace safereflex
