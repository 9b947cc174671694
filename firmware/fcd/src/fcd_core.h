// Portable FCD core: safety state machine, force loop, protocol handling.
// Freestanding C++11: no Arduino headers, no C++ standard library. The board
// layer (fcd.ino) and the host emulator feed it time, sensors and serial bytes
// and apply the motor duty it returns.
#ifndef FCD_CORE_H
#define FCD_CORE_H

#include <stddef.h>
#include <stdint.h>

#include "fcd_protocol.h"

namespace fcd {

enum State : uint8_t { kIdle = 0, kArmed = 1, kActive = 2, kFault = 3 };

// Latched until DISARM with the cause gone.
enum FaultBits : uint8_t {
  kFaultEstop = 1 << 0,
  kFaultWatchdog = 1 << 1,  // no valid host frame for watchdog_us
  kFaultOverforce = 1 << 2,
  kFaultSensor = 1 << 3,  // load cell silent for sensor_timeout_us
};

enum FlagBits : uint8_t {
  kFlagHold = 1 << 0,      // reel locked
  kFlagEstopIn = 1 << 1,   // e-stop input active now
  kFlagAtLimit = 1 << 2,   // reel at a travel limit, motion blocked
  kFlagReleased = 1 << 3,  // FAULT and tension released
  kFlagTared = 1 << 4,
};

struct Config {
  // Force loop (runs on each load-cell sample). Duty is +1 = full retract.
  float kp = 0.2f;        // duty per N of force error
  float ki = 0.5f;        // duty per N s
  float kd_reel = 0.3f;   // duty per m/s of retract speed: the derivative term,
                          // taken from the encoder since dF/dt ~ K_rope * v and
                          // the load cell is too noisy to differentiate
  float kff = 0.005f;     // duty per N of setpoint: holds the gear's back-drive
  float i_max = 0.3f;     // integrator clamp (duty)
  float duty_max = 1.0f;
  float hold_kp = 20.0f;  // duty per m of reel position error when locked
  // Limits.
  float force_set_max = 60.0f;  // largest accepted setpoint [N]
  float force_fault = 80.0f;    // measured force that trips OVERFORCE [N]
  uint8_t overforce_samples = 3;
  float reel_min = 0.05f;  // string paid out [m]
  float reel_max = 0.60f;
  float reel_boot = 0.55f;  // position assumed at power-up [m]
  // Sensors: 1200 counts/rev on a 20 mm radius reel; HX711 on a 50 kg cell.
  float m_per_count = 1.0471976e-4f;
  float n_per_count = 1.0f / 8560.0f;
  // Timing.
  uint32_t watchdog_us = 200000;
  uint32_t sensor_timeout_us = 100000;
  uint32_t telemetry_period_us = 10000;
  // Fault reaction: pay out at release_duty until force < released_force.
  float release_duty = 1.0f;
  float released_force = 1.0f;
};

struct Inputs {
  uint32_t now_us;  // free-running microsecond clock (wraps)
  int32_t encoder_counts;  // + = string paid out
  bool estop;              // true = e-stop pressed (or its wire broken)
  bool load_ready;         // load_raw holds a new sample
  int32_t load_raw;        // HX711 counts
};

class Core {
 public:
  explicit Core(const Config& cfg = Config());
  void reset(uint32_t now_us, int32_t encoder_counts);

  // Bytes from the host; handled at the time of the last step().
  void receive(const uint8_t* data, size_t n);
  // One control step; returns the motor duty in [-duty_max, duty_max].
  float step(const Inputs& in);

  // Pending outgoing bytes; tx_consume(n) once the first n have been sent.
  const uint8_t* tx_data() const { return tx_; }
  size_t tx_len() const { return tx_len_; }
  void tx_consume(size_t n);

  State state() const { return state_; }
  uint8_t faults() const { return faults_; }
  uint8_t flags() const;
  float force() const { return force_; }
  float setpoint() const { return setpoint_; }
  float reel() const { return reel_; }
  float duty() const { return duty_; }
  uint16_t rx_errors() const { return static_cast<uint16_t>(decoder_.errors() + rejected_); }

 private:
  void handle(const Packet& p);
  uint8_t command(uint8_t type, const uint8_t* payload, size_t len);
  void trip(uint8_t fault);
  void force_loop(float dt);
  float hold_duty() const;
  float release_duty() const;
  void send_telemetry();

  Config cfg_;
  FrameDecoder decoder_;
  State state_;
  uint8_t faults_;
  uint32_t now_us_;
  int32_t enc_zero_;
  float reel_, reel_speed_;  // [m], [m/s] (+ = paying out)
  float reel_at_sample_;
  // Load cell.
  bool have_sample_, tared_;
  int32_t load_raw_, load_offset_;
  uint32_t last_sample_us_;
  float force_;
  uint8_t over_count_;
  // Control.
  float setpoint_, integ_, loop_duty_, duty_, hold_pos_;
  bool hold_, estop_, at_limit_;
  // Link.
  bool have_seq_;
  uint16_t last_seq_, cmd_seq_;
  uint8_t cmd_result_;
  uint16_t rejected_, tx_seq_;
  uint32_t last_rx_us_, last_tel_us_;
  uint8_t tx_[2 * kMaxFrame];
  size_t tx_len_;
};

}  // namespace fcd

#endif  // FCD_CORE_H
