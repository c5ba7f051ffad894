#include "app/SteadyStop.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace rheodem::app {

SteadyStop::SteadyStop(const io::Scene& scene, double strain_per_step) : enabled_(scene.stops_when_steady()) {
  if (scene.stops_when_steady()) {
    test_.target_error = *scene.target_error;
    test_.min_strain = *scene.min_strain;
  }
  const auto steps = static_cast<std::int64_t>(std::ceil(kCheckStrain / std::max(strain_per_step, 1e-300)));
  every_ = std::max<std::int64_t>(1, (steps + scene.sample_every - 1) / scene.sample_every) * scene.sample_every;
}

io::StoppingReport SteadyStop::verdict(const std::vector<core::StressSample>& samples, const io::Scene& scene) const {
  io::StoppingReport r;
  r.mode = enabled_ ? "steady" : "length";
  r.target_error = test_.target_error;
  r.test = test(samples);
  r.transient_end_strain = r.test.transient_end_strain;
  if (!enabled_ && r.test.settled && scene.gammadot_hat > 0.0 && r.transient_end_strain > scene.discard_strain)
    r.warning = "the averages include part of the start-up transient: MSER-5 finds it ends at strain " +
                std::to_string(r.transient_end_strain) +
                ", after run.discard_strain = " + std::to_string(scene.discard_strain);
  return r;
}

}  // namespace rheodem::app
