// The core closed around the plant model at a fixed 1 kHz step, as the board's
// main loop would run it. Shared by the emulator and the host tests.
#ifndef FCD_RIG_H
#define FCD_RIG_H

#include <cstdint>

#include "../src/fcd_core.h"
#include "plant.h"

namespace fcd {

class Rig {
 public:
  static const uint32_t kStepUs = 1000;

  Rig(const Config& cfg, const PlantParams& pp, uint32_t seed)
      : core(cfg), plant(pp, seed), now_us(0), estop(false), duty_(0.0f) {
    core.reset(0, plant.encoder_counts());
  }

  // Advances the device clock by us microseconds.
  void advance(uint32_t us) {
    while (us > 0) {
      uint32_t h = us < kStepUs ? us : kStepUs;
      us -= h;
      plant.step(h * 1e-6, duty_);
      now_us += h;
      Inputs in;
      in.now_us = now_us;
      in.encoder_counts = plant.encoder_counts();
      in.estop = estop;
      in.load_raw = 0;
      in.load_ready = plant.load_sample(now_us, &in.load_raw);
      duty_ = core.step(in);
    }
  }

  Core core;
  Plant plant;
  uint32_t now_us;
  bool estop;

 private:
  float duty_;
};

}  // namespace fcd

#endif  // FCD_RIG_H
