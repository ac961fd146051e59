#include "safereflex/config_error.hpp"

#include <cctype>

namespace safereflex {

ConfigError::ConfigError(std::string field, int index, std::string message)
    : std::invalid_argument(std::move(message)), field_(std::move(field)), index_(index) {}

ConfigError ConfigError::within(const std::string& parent) const {
  const std::string message = what();
  // the message names the field first: "r_low[2] = ..." (not "r_low_fraction ...")
  const bool leads = message.compare(0, field_.size(), field_) == 0 &&
                     (message.size() == field_.size() ||
                      !(std::isalnum(static_cast<unsigned char>(message[field_.size()])) || message[field_.size()] == '_'));
  return ConfigError(parent + "." + field_, index_, leads ? parent + "." + message : message);
}

}  // namespace safereflex
