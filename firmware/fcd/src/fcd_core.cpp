#include "fcd_core.h"

#include <string.h>

namespace fcd {

namespace {

float clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

// False for NaN and +-inf, without <math.h>.
bool finite(float x) { return (x - x) == 0.0f; }

}  // namespace

Core::Core(const Config& cfg) : cfg_(cfg) { reset(0, 0); }

void Core::reset(uint32_t now_us, int32_t encoder_counts) {
  decoder_ = FrameDecoder();
  state_ = kIdle;
  faults_ = 0;
  now_us_ = now_us;
  enc_zero_ = encoder_counts;
  reel_ = reel_at_sample_ = cfg_.reel_boot;
  reel_speed_ = 0.0f;
  have_sample_ = tared_ = false;
  load_raw_ = load_offset_ = 0;
  last_sample_us_ = now_us;
  force_ = 0.0f;
  over_count_ = 0;
  setpoint_ = integ_ = loop_duty_ = duty_ = 0.0f;
  hold_pos_ = reel_;
  hold_ = estop_ = at_limit_ = false;
  have_seq_ = false;
  last_seq_ = cmd_seq_ = 0;
  cmd_result_ = kResultOk;
  rejected_ = tx_seq_ = 0;
  last_rx_us_ = last_tel_us_ = now_us;
  tx_len_ = 0;
}

uint8_t Core::flags() const {
  uint8_t f = 0;
  if (hold_) f |= kFlagHold;
  if (estop_) f |= kFlagEstopIn;
  if (at_limit_) f |= kFlagAtLimit;
  if (state_ == kFault && release_duty() == 0.0f) f |= kFlagReleased;
  if (tared_) f |= kFlagTared;
  return f;
}

void Core::receive(const uint8_t* data, size_t n) {
  Packet p;
  for (size_t i = 0; i < n; ++i) {
    if (decoder_.push(data[i], &p)) handle(p);
  }
}

void Core::handle(const Packet& p) {
  // Accept only sequence numbers ahead of the last one (mod 2^16, within half
  // the range): drops duplicates and stale replays. The host starts from the
  // last_seq it reads in telemetry.
  uint16_t ahead = static_cast<uint16_t>(p.seq - last_seq_);
  if (have_seq_ && (ahead == 0 || ahead >= 0x8000)) {
    ++rejected_;
    return;
  }
  have_seq_ = true;
  last_seq_ = p.seq;
  if (p.type == kMsgPing) {
    if (p.len == 0) {
      last_rx_us_ = now_us_;
    } else {
      ++rejected_;
    }
    return;
  }
  cmd_seq_ = p.seq;
  cmd_result_ = command(p.type, p.payload, p.len);
  if (cmd_result_ != kResultUnknown && cmd_result_ != kResultBadLength) last_rx_us_ = now_us_;
}

uint8_t Core::command(uint8_t type, const uint8_t* payload, size_t len) {
  size_t want;
  switch (type) {
    case kMsgArm: case kMsgDisarm: case kMsgTare: want = 0; break;
    case kMsgSetForce: want = 4; break;
    case kMsgHold: want = 1; break;
    default: return kResultUnknown;
  }
  if (len != want) return kResultBadLength;
  bool engaged = state_ == kArmed || state_ == kActive;

  switch (type) {
    case kMsgArm:
      if (engaged) return kResultOk;
      if (state_ == kFault) return kResultBadState;
      if (estop_) return kResultEstop;
      if (!have_sample_) return kResultNoSensor;
      state_ = kArmed;
      setpoint_ = integ_ = loop_duty_ = 0.0f;
      hold_ = false;
      hold_pos_ = reel_;
      last_rx_us_ = now_us_;
      return kResultOk;
    case kMsgDisarm:
      if (state_ == kFault) {
        if (estop_) return kResultEstop;
        faults_ = 0;
      }
      state_ = kIdle;
      hold_ = false;
      setpoint_ = integ_ = loop_duty_ = 0.0f;
      return kResultOk;
    case kMsgSetForce: {
      float f = get_f32(payload);
      if (!finite(f) || f < 0.0f || f > cfg_.force_set_max) return kResultBadValue;
      if (!engaged) return kResultBadState;
      if (state_ == kArmed) {
        state_ = kActive;
        integ_ = 0.0f;
      }
      setpoint_ = f;
      return kResultOk;
    }
    case kMsgTare:
      if (state_ != kIdle) return kResultBadState;
      if (!have_sample_) return kResultNoSensor;
      load_offset_ = load_raw_;
      force_ = 0.0f;
      tared_ = true;
      return kResultOk;
    case kMsgHold:
      if (payload[0] > 1) return kResultBadValue;
      if (!engaged) return kResultBadState;
      hold_ = payload[0] == 1;
      hold_pos_ = reel_;
      return kResultOk;
  }
  return kResultUnknown;
}

void Core::trip(uint8_t fault) {
  faults_ |= fault;
  if (state_ != kFault) {
    state_ = kFault;
    hold_ = false;
    setpoint_ = integ_ = loop_duty_ = 0.0f;
  }
}

void Core::force_loop(float dt) {
  float v_retract = -reel_speed_;
  float e = setpoint_ - force_;
  float ff = cfg_.kff * setpoint_;
  float u = ff + cfg_.kp * e + integ_ - cfg_.kd_reel * v_retract;
  // Anti-windup: integrate only while the output can still act on the error.
  bool pushing_sat = (u >= cfg_.duty_max && e > 0.0f) || (u <= -cfg_.duty_max && e < 0.0f);
  bool blocked = (reel_ <= cfg_.reel_min && e > 0.0f) || (reel_ >= cfg_.reel_max && e < 0.0f);
  if (!pushing_sat && !blocked) {
    integ_ = clampf(integ_ + cfg_.ki * e * dt, -cfg_.i_max, cfg_.i_max);
  }
  loop_duty_ = ff + cfg_.kp * e + integ_ - cfg_.kd_reel * v_retract;
}

float Core::hold_duty() const {
  // Paid out too far -> retract; the force term carries the back-drive load.
  return cfg_.hold_kp * (reel_ - hold_pos_) + cfg_.kff * force_;
}

float Core::release_duty() const {
  if (force_ > cfg_.released_force && reel_ < cfg_.reel_max) return -cfg_.release_duty;
  return 0.0f;
}

float Core::step(const Inputs& in) {
  now_us_ = in.now_us;
  reel_ = cfg_.reel_boot + static_cast<float>(in.encoder_counts - enc_zero_) * cfg_.m_per_count;
  estop_ = in.estop;
  bool engaged = state_ == kArmed || state_ == kActive;

  if (in.load_ready) {
    float dt = static_cast<float>(now_us_ - last_sample_us_) * 1e-6f;
    last_sample_us_ = now_us_;
    load_raw_ = in.load_raw;
    if (!tared_) {  // power up with the rope slack: first sample is zero
      load_offset_ = in.load_raw;
      tared_ = true;
    }
    force_ = static_cast<float>(load_raw_ - load_offset_) * cfg_.n_per_count;
    if (have_sample_ && dt > 0.0f) {
      reel_speed_ = (reel_ - reel_at_sample_) / dt;
      if (state_ == kActive && !hold_) force_loop(clampf(dt, 0.0f, 0.05f));
    }
    reel_at_sample_ = reel_;
    have_sample_ = true;
    over_count_ = force_ > cfg_.force_fault ? static_cast<uint8_t>(over_count_ + 1) : 0;
  }

  if (estop_) trip(kFaultEstop);
  if (engaged) {
    if (now_us_ - last_rx_us_ > cfg_.watchdog_us) trip(kFaultWatchdog);
    if (now_us_ - last_sample_us_ > cfg_.sensor_timeout_us) trip(kFaultSensor);
    if (over_count_ >= cfg_.overforce_samples) trip(kFaultOverforce);
  }

  float u = 0.0f;
  switch (state_) {
    case kIdle: u = 0.0f; break;
    case kArmed: u = hold_duty(); break;
    case kActive: u = hold_ ? hold_duty() : loop_duty_; break;
    case kFault: u = release_duty(); break;
  }
  // Travel limits: never drive further past an end.
  at_limit_ = (reel_ <= cfg_.reel_min && u > 0.0f) || (reel_ >= cfg_.reel_max && u < 0.0f);
  if (at_limit_) u = 0.0f;
  duty_ = clampf(u, -cfg_.duty_max, cfg_.duty_max);

  if (now_us_ - last_tel_us_ >= cfg_.telemetry_period_us) {
    // Fixed cadence; after a long stall restart it instead of bursting.
    last_tel_us_ = now_us_ - last_tel_us_ >= 2 * cfg_.telemetry_period_us
                       ? now_us_
                       : last_tel_us_ + cfg_.telemetry_period_us;
    send_telemetry();
  }
  return duty_;
}

void Core::tx_consume(size_t n) {
  if (n >= tx_len_) {
    tx_len_ = 0;
    return;
  }
  memmove(tx_, tx_ + n, tx_len_ - n);
  tx_len_ -= n;
}

void Core::send_telemetry() {
  uint8_t p[kTelemetryLen];
  put_u32(p + 0, now_us_);
  put_f32(p + 4, force_);
  put_f32(p + 8, setpoint_);
  put_f32(p + 12, reel_);
  put_f32(p + 16, reel_speed_);
  put_f32(p + 20, duty_);
  p[24] = state_;
  p[25] = faults_;
  p[26] = flags();
  p[27] = cmd_result_;
  put_u16(p + 28, last_seq_);
  put_u16(p + 30, cmd_seq_);
  put_u16(p + 32, rx_errors());
  if (tx_len_ + kMaxFrame > sizeof(tx_)) return;  // link backed up: drop this one
  tx_len_ += encode_frame(kMsgTelemetry, tx_seq_++, p, sizeof(p), tx_ + tx_len_, kMaxFrame);
}

}  // namespace fcd
