// The steady-state stopping rule of a run (analysis/SteadyDetection.hpp, docs/model.md §M12): tested every
// kCheckStrain of strain, at a sampling step, so that the steps it is tested at depend only on the scene and dt (the
// same on every rank count and after a restart).
#pragma once

#include <cstdint>
#include <vector>

#include "analysis/SteadyDetection.hpp"
#include "core/Simulation.hpp"
#include "io/RunOutput.hpp"
#include "io/Scene.hpp"

namespace rheodem::app {

class SteadyStop {
 public:
  static constexpr double kCheckStrain = 0.05;

  /// `strain_per_step`: γ̇ dt.
  SteadyStop(const io::Scene& scene, double strain_per_step);
  bool checks_at(std::int64_t step) const { return enabled_ && step % every_ == 0; }
  analysis::SteadyVerdict test(const std::vector<core::StressSample>& samples) const {
    return analysis::test_steady(samples, test_);
  }
  /// The verdict at the end of a run, for summary.json and the console. A fixed-length run is tested too (with the
  /// default target), so that a user learns whether its discarded start-up covered the transient.
  io::StoppingReport verdict(const std::vector<core::StressSample>& samples, const io::Scene& scene) const;

 private:
  bool enabled_;
  analysis::SteadyTest test_;
  std::int64_t every_ = 1;
};

}  // namespace rheodem::app
