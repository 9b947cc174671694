// Host-side physics for the FCD emulator: DC gear motor driving the reel,
// elastic rope to a person at a prescribed distance, HX711 load cell.
#ifndef FCD_PLANT_H
#define FCD_PLANT_H

#include <cstdint>
#include <random>

namespace fcd {

struct PlantParams {
  // Rope (docs/design.md defaults).
  double K = 200.0;   // N/m
  double L0 = 0.8;    // m
  double c = 5.0;     // N s/m while taut
  // Person: distance from the reel's fixed point to the hand.
  double distance = 1.35;     // m; rope slack at the boot reel position
  double dist_amp = 0.0;      // m, sinusoidal sway amplitude
  double dist_period = 8.0;   // s
  // Motor and reel: speed = v_noload * (duty - F / f_stall), first-order lag.
  double v_noload = 0.5;  // m/s at full duty, no load
  double f_stall = 200.0; // N at the string that stalls full duty (back-drive)
  double tau = 0.03;      // s
  double stop_min = 0.03, stop_max = 0.62;  // mechanical end stops [m]
  double reel_boot = 0.55;
  double m_per_count = 1.0471976e-4;
  // Load cell.
  double noise = 0.3;          // N, standard deviation per sample
  uint32_t lc_period_us = 12500;  // 80 Hz
  double counts_per_n = 8560.0;
  int32_t lc_offset = 12345;   // raw reading at zero force
};

class Plant {
 public:
  Plant(const PlantParams& p, uint32_t seed);
  // Advances dt seconds at motor duty u (+ = retract). In HIL mode the rope
  // is outside: the tension set by set_external_tension() is used instead.
  void step(double dt, double duty);
  void set_external_tension(double f) { external_ = true; ext_tension_ = f; }
  // True when the HX711 has a new sample at now_us: the mean tension over
  // its conversion period plus noise.
  bool load_sample(uint32_t now_us, int32_t* raw);

  int32_t encoder_counts() const;
  double reel() const { return s_; }
  double tension() const { return tension_; }
  double distance() const { return d_; }
  double time() const { return t_; }

 private:
  double rope_tension(double v_payout) const;

  PlantParams p_;
  std::mt19937 rng_;
  std::normal_distribution<double> gauss_;
  double t_, s_, v_, d_, tension_;
  bool external_;
  double ext_tension_;
  double acc_;
  int acc_n_;
  uint32_t next_sample_us_;
};

}  // namespace fcd

#endif  // FCD_PLANT_H
