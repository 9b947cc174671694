#include "plant.h"

#include <algorithm>
#include <cmath>

namespace fcd {

Plant::Plant(const PlantParams& p, uint32_t seed)
    : p_(p), rng_(seed), gauss_(0.0, 1.0), t_(0.0), s_(p.reel_boot), v_(0.0),
      d_(p.distance), tension_(0.0), external_(false), ext_tension_(0.0),
      acc_(0.0), acc_n_(0), next_sample_us_(p.lc_period_us) {
  tension_ = rope_tension(0.0);
}

double Plant::rope_tension(double v_payout) const {
  double stretch = d_ - s_ - p_.L0;
  if (stretch <= 0.0) return 0.0;
  // Paying out shortens the stretch, so damping opposes v_payout.
  return std::max(0.0, p_.K * stretch - p_.c * v_payout);
}

void Plant::step(double dt, double duty) {
  const double kTwoPi = 6.283185307179586;
  t_ += dt;
  d_ = p_.distance + p_.dist_amp * std::sin(kTwoPi * t_ / p_.dist_period);
  double f = external_ ? ext_tension_ : tension_;
  double v_target = p_.v_noload * (duty - f / p_.f_stall);  // + = retract
  v_ += dt * (v_target - v_) / p_.tau;
  s_ -= v_ * dt;
  if (s_ < p_.stop_min || s_ > p_.stop_max) {
    s_ = std::min(std::max(s_, p_.stop_min), p_.stop_max);
    v_ = 0.0;
  }
  tension_ = external_ ? ext_tension_ : rope_tension(-v_);
  acc_ += tension_;
  ++acc_n_;
}

bool Plant::load_sample(uint32_t now_us, int32_t* raw) {
  if (static_cast<int32_t>(now_us - next_sample_us_) < 0 || acc_n_ == 0) return false;
  next_sample_us_ += p_.lc_period_us;
  double f = acc_ / acc_n_ + p_.noise * gauss_(rng_);
  acc_ = 0.0;
  acc_n_ = 0;
  *raw = p_.lc_offset + static_cast<int32_t>(std::lround(f * p_.counts_per_n));
  return true;
}

int32_t Plant::encoder_counts() const {
  return static_cast<int32_t>(std::floor((s_ - p_.reel_boot) / p_.m_per_count));
}

}  // namespace fcd
