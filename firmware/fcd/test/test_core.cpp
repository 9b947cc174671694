// Host tests of the portable core: codec, state machine, safety, force loop.
#include <cmath>
#include <cstring>
#include <vector>

#include "../emulator/rig.h"
#include "../src/fcd_core.h"
#include "../src/fcd_protocol.h"
#include "tiny_test.h"

using namespace fcd;

namespace {

struct Telemetry {
  uint16_t tx_seq;
  uint32_t t_us;
  float force, setpoint, reel, reel_speed, duty;
  uint8_t state, faults, flags, cmd_result;
  uint16_t last_seq, cmd_seq, rx_errors;
};

// Plays the host: sends commands and collects telemetry.
struct Host {
  // Boots the rig for 50 ms so that the load cell has a first sample.
  explicit Host(Rig* r) : rig(r), seq(1) { run_ms(50); }

  void send(uint8_t type, const uint8_t* payload = nullptr, size_t len = 0) {
    uint8_t frame[kMaxFrame];
    size_t n = encode_frame(type, seq++, payload, len, frame, sizeof(frame));
    rig->core.receive(frame, n);
  }
  void set_force(float f) {
    uint8_t p[4];
    put_f32(p, f);
    send(kMsgSetForce, p, 4);
  }
  void hold(uint8_t on) { send(kMsgHold, &on, 1); }

  // Advances the rig in 1 ms steps, pinging every ping_ms (0 = never).
  void run_ms(int ms, int ping_ms = 40) {
    for (int i = 0; i < ms; ++i) {
      if (ping_ms && (elapsed_ms++ % ping_ms) == 0) send(kMsgPing);
      rig->advance(1000);
      collect();
    }
  }
  void collect() {
    Packet p;
    for (size_t i = 0; i < rig->core.tx_len(); ++i) {
      if (dec.push(rig->core.tx_data()[i], &p) && p.type == kMsgTelemetry &&
          p.len == kTelemetryLen) {
        const uint8_t* b = p.payload;
        Telemetry t = {p.seq, get_u32(b), get_f32(b + 4), get_f32(b + 8), get_f32(b + 12),
                       get_f32(b + 16), get_f32(b + 20), b[24], b[25], b[26], b[27],
                       get_u16(b + 28), get_u16(b + 30), get_u16(b + 32)};
        log.push_back(t);
      }
    }
    rig->core.tx_consume(rig->core.tx_len());
  }
  const Telemetry& last() const { return log.back(); }

  Rig* rig;
  uint16_t seq;
  int elapsed_ms = 0;
  FrameDecoder dec;
  std::vector<Telemetry> log;
};

PlantParams quiet_plant() {
  PlantParams p;
  p.noise = 0.0;
  return p;
}

}  // namespace

TEST(crc16_matches_ccitt_false_check_value) {
  const uint8_t msg[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
  CHECK(crc16(msg, sizeof(msg)) == 0x29B1);
}

TEST(frame_roundtrip_with_zero_bytes) {
  uint8_t payload[kMaxPayload];
  for (size_t i = 0; i < sizeof(payload); ++i) payload[i] = static_cast<uint8_t>(i % 3 == 0 ? 0 : i);
  uint8_t frame[kMaxFrame];
  size_t n = encode_frame(0x42, 0x0100, payload, sizeof(payload), frame, sizeof(frame));
  CHECK(n > 0 && frame[n - 1] == 0);
  for (size_t i = 0; i + 1 < n; ++i) CHECK(frame[i] != 0);
  FrameDecoder d;
  Packet p;
  bool got = false;
  for (size_t i = 0; i < n; ++i) got = d.push(frame[i], &p);
  CHECK(got);
  CHECK(p.type == 0x42 && p.seq == 0x0100 && p.len == sizeof(payload));
  CHECK(std::memcmp(p.payload, payload, sizeof(payload)) == 0);
  CHECK(d.errors() == 0);
}

TEST(decoder_rejects_corrupt_truncated_and_oversize_then_recovers) {
  uint8_t good[kMaxFrame];
  uint8_t payload[4] = {1, 2, 3, 4};
  size_t n = encode_frame(kMsgSetForce, 7, payload, 4, good, sizeof(good));
  FrameDecoder d;
  Packet p;
  // Bit flip.
  for (size_t i = 0; i < n; ++i) CHECK(!d.push(i == 3 ? good[i] ^ 0x10 : good[i], &p));
  // Truncated: the tail is lost, the delimiter arrives.
  for (size_t i = 0; i < 4; ++i) CHECK(!d.push(good[i], &p));
  CHECK(!d.push(0, &p));
  // Garbage longer than any frame.
  for (int i = 0; i < 300; ++i) CHECK(!d.push(0x55, &p));
  CHECK(!d.push(0, &p));
  CHECK(d.errors() == 3);
  bool got = false;
  for (size_t i = 0; i < n; ++i) got = d.push(good[i], &p);
  CHECK(got && p.seq == 7);
}

TEST(boots_idle_and_streams_telemetry_at_100_hz) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.log.clear();
  h.run_ms(950, 0);
  CHECK(h.log.size() == 95);
  CHECK(h.last().state == kIdle);
  CHECK((h.last().flags & kFlagTared) != 0);
  CHECK_NEAR(h.last().reel, 0.55f, 1e-3f);
  CHECK(h.last().t_us == 1000000);
  CHECK(static_cast<uint16_t>(h.log[5].tx_seq - h.log[4].tx_seq) == 1);
}

TEST(state_machine_transitions_and_refusals) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.set_force(10.0f);
  h.run_ms(20);
  CHECK(h.last().cmd_result == kResultBadState);
  h.send(kMsgArm);
  h.run_ms(20);
  CHECK(h.last().state == kArmed && h.last().cmd_result == kResultOk);
  h.send(kMsgTare);
  h.run_ms(20);
  CHECK(h.last().cmd_result == kResultBadState);
  h.set_force(10.0f);
  h.run_ms(20);
  CHECK(h.last().state == kActive && h.last().setpoint == 10.0f);
  h.hold(1);
  h.run_ms(20);
  CHECK((h.last().flags & kFlagHold) != 0);
  h.hold(0);
  h.send(kMsgDisarm);
  h.run_ms(20);
  CHECK(h.last().state == kIdle && h.last().duty == 0.0f);
  CHECK(h.last().cmd_seq == h.seq - 1 || h.last().cmd_seq == h.seq - 2);
}

TEST(bad_payloads_are_refused_with_a_reason) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.run_ms(20);
  const float bad[] = {NAN, INFINITY, -1.0f, 60.5f};
  for (float f : bad) {
    h.set_force(f);
    h.run_ms(15);
    CHECK(h.last().cmd_result == kResultBadValue);
  }
  uint8_t two[2] = {0, 0};
  h.send(kMsgSetForce, two, 2);
  h.run_ms(15);
  CHECK(h.last().cmd_result == kResultBadLength);
  h.send(0x3F);
  h.run_ms(15);
  CHECK(h.last().cmd_result == kResultUnknown);
  h.hold(2);
  h.run_ms(15);
  CHECK(h.last().cmd_result == kResultBadValue);
  CHECK(h.last().state == kArmed);
}

TEST(duplicate_and_stale_sequence_numbers_are_dropped) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.seq = 100;
  h.send(kMsgArm);
  h.run_ms(15, 0);
  h.seq = 100;
  h.send(kMsgDisarm);  // duplicate seq 1: must not disarm
  h.run_ms(15);
  CHECK(h.last().state == kArmed);
  CHECK(h.last().rx_errors == 1);
  CHECK(h.last().last_seq == 100);
  h.seq = 60000;  // more than half the range behind: stale
  h.send(kMsgDisarm);
  h.run_ms(15, 0);
  CHECK(h.last().state == kArmed);
  h.seq = 300;  // ahead: accepted
  h.send(kMsgDisarm);
  h.run_ms(15, 0);
  CHECK(h.last().state == kIdle && h.last().last_seq == 300);
}

TEST(watchdog_trips_after_200_ms_and_releases_tension) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.set_force(20.0f);
  h.run_ms(1500);
  CHECK_NEAR(h.last().force, 20.0f, 0.5f);
  uint32_t t_last = rig.now_us;  // the last ping was sent at most 40 ms before
  h.run_ms(155, 0);
  CHECK(h.last().state == kActive);
  h.run_ms(100, 0);
  CHECK(h.last().state == kFault && (h.last().faults & kFaultWatchdog));
  CHECK(h.last().duty < 0.0f);
  h.run_ms(400, 0);
  CHECK(h.last().force < 1.5f);
  CHECK((h.last().flags & kFlagReleased) != 0);
  CHECK(rig.now_us - t_last < 1000000);
}

TEST(estop_faults_from_any_state_and_blocks_clearing) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.set_force(25.0f);
  h.run_ms(1000);
  rig.estop = true;
  h.run_ms(2);
  CHECK(rig.core.state() == kFault);
  h.run_ms(500);
  CHECK(h.last().state == kFault && (h.last().faults & kFaultEstop));
  CHECK(h.last().force < 1.5f);
  h.send(kMsgDisarm);
  h.run_ms(15);
  CHECK(h.last().cmd_result == kResultEstop && h.last().state == kFault);
  h.send(kMsgArm);
  h.run_ms(15);
  CHECK(h.last().cmd_result == kResultBadState);
  rig.estop = false;
  h.run_ms(2);  // the core samples the input on its next step
  h.send(kMsgDisarm);
  h.run_ms(15);
  CHECK(h.last().state == kIdle && h.last().faults == 0);
}

TEST(force_step_10_to_30_meets_spec) {
  PlantParams pp;  // with the 0.3 N load-cell noise
  for (uint32_t seed = 1; seed <= 5; ++seed) {
    Rig rig(Config(), pp, seed);
    Host h(&rig);
    h.send(kMsgArm);
    h.set_force(10.0f);
    h.run_ms(1500);
    uint32_t t0 = rig.now_us;
    h.set_force(30.0f);
    size_t start = h.log.size();
    h.run_ms(1000);
    double t90 = -1.0, peak = 0.0;
    for (size_t i = start; i < h.log.size(); ++i) {
      const Telemetry& t = h.log[i];
      if (t90 < 0 && t.force >= 28.0f) t90 = (t.t_us - t0) * 1e-6;
      if (t.force > peak) peak = t.force;
    }
    std::printf("  seed %u: t90 %.3f s, overshoot %.1f %%\n", seed, t90, (peak - 30.0) / 20.0 * 100.0);
    CHECK(t90 > 0.0 && t90 <= 0.3);
    CHECK(peak <= 32.0);
    CHECK_NEAR(h.last().force, 30.0f, 1.0f);
  }
}

TEST(integrator_does_not_wind_up_at_travel_limit) {
  PlantParams pp = quiet_plant();
  pp.distance = 1.0;  // 60 N would need the string shorter than reel_min
  Rig rig(Config(), pp, 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.set_force(60.0f);
  h.run_ms(3000);
  CHECK_NEAR(h.last().reel, 0.05f, 2e-3f);
  CHECK((h.last().flags & kFlagAtLimit) != 0);
  h.set_force(10.0f);
  size_t start = h.log.size();
  h.run_ms(600);
  float low = 100.0f;
  for (size_t i = start; i < h.log.size(); ++i) low = std::min(low, h.log[i].force);
  CHECK(low > 8.0f);
  CHECK_NEAR(h.last().force, 10.0f, 0.5f);
}

TEST(hold_locks_the_reel_against_a_moving_person) {
  PlantParams pp = quiet_plant();
  pp.dist_amp = 0.05;
  pp.dist_period = 2.0;
  Rig rig(Config(), pp, 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.set_force(20.0f);
  h.run_ms(1000);
  h.hold(1);
  h.run_ms(10);
  float locked = h.last().reel;
  h.run_ms(2000);
  for (size_t i = h.log.size() - 150; i < h.log.size(); ++i) CHECK_NEAR(h.log[i].reel, locked, 3e-3f);
}

TEST(overforce_and_silent_sensor_trip_faults) {
  Rig rig(Config(), quiet_plant(), 1);
  Host h(&rig);
  h.send(kMsgArm);
  h.run_ms(20);
  rig.plant.set_external_tension(90.0);
  h.run_ms(60);
  CHECK(h.last().state == kFault && (h.last().faults & kFaultOverforce));

  Core core{Config()};
  Inputs in = {0, 0, false, true, 1000};
  core.step(in);
  uint8_t frame[kMaxFrame];
  size_t n = encode_frame(kMsgArm, 1, nullptr, 0, frame, sizeof(frame));
  core.receive(frame, n);
  CHECK(core.state() == kArmed);
  in.load_ready = false;
  for (uint32_t t = 1000; t <= 100000; t += 1000) {
    in.now_us = t;
    core.step(in);
  }
  CHECK(core.state() == kArmed);
  in.now_us = 101000;
  core.step(in);
  CHECK(core.state() == kFault && (core.faults() & kFaultSensor));
}

int main() { return tiny::run_all(); }
