// FCD board layer for the Arduino MEGA2560: HX711 load cell (80 Hz), reel
// quadrature encoder, PWM+DIR H-bridge, e-stop. Everything else is the
// portable core in src/. Plain C++ so the Makefile can build it without the
// IDE's sketch preprocessing (the IDE builds it too).
#include <Arduino.h>

#include "src/fcd_core.h"

namespace {

// Wiring (see README.md).
const uint8_t kPinEncA = 2;    // INT4
const uint8_t kPinEncB = 3;    // INT5
const uint8_t kPinHxDout = 4;
const uint8_t kPinHxSck = 5;
const uint8_t kPinEstop = 7;   // NC contact to GND; open (pressed or cut) = stop
const uint8_t kPinMotorDir = 8;
const uint8_t kPinMotorPwm = 9;  // timer 2, OC2B
const uint8_t kPinLed = 13;

// Flip these if the reel counts or drives the wrong way: +duty must retract
// (more tension) and paying out must count up.
const int8_t kEncoderSign = 1;
const int8_t kMotorSign = 1;

fcd::Core core;
volatile int32_t g_counts = 0;
volatile uint8_t g_ab = 0;

void encoder_isr() {
  // x4 quadrature decoding: index = previous AB << 2 | current AB.
  static const int8_t kStep[16] = {0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0};
  uint8_t ab = static_cast<uint8_t>((digitalRead(kPinEncA) << 1) | digitalRead(kPinEncB));
  g_counts += kStep[(g_ab << 2) | ab];
  g_ab = ab;
}

int32_t encoder_counts() {
  noInterrupts();
  int32_t c = g_counts;
  interrupts();
  return kEncoderSign * c;
}

void hx711_pulse() {
  // SCK high for > 60 us powers the HX711 down: keep interrupts out of it.
  noInterrupts();
  digitalWrite(kPinHxSck, HIGH);
  delayMicroseconds(1);
  digitalWrite(kPinHxSck, LOW);
  interrupts();
}

// Non-blocking: false until the HX711 has a conversion ready (80 Hz with its
// RATE pin tied high). 25 pulses select channel A, gain 128 for the next one.
bool hx711_read(int32_t* raw) {
  if (digitalRead(kPinHxDout) == HIGH) return false;
  uint32_t v = 0;
  for (uint8_t i = 0; i < 24; ++i) {
    noInterrupts();
    digitalWrite(kPinHxSck, HIGH);
    delayMicroseconds(1);
    v = (v << 1) | static_cast<uint32_t>(digitalRead(kPinHxDout));
    digitalWrite(kPinHxSck, LOW);
    interrupts();
  }
  hx711_pulse();
  if (v & 0x800000UL) v |= 0xFF000000UL;  // sign-extend 24 bits
  *raw = static_cast<int32_t>(v);
  return true;
}

void motor_write(float duty) {
  float d = duty * kMotorSign;
  digitalWrite(kPinMotorDir, d >= 0.0f ? HIGH : LOW);
  float m = d >= 0.0f ? d : -d;
  analogWrite(kPinMotorPwm, static_cast<int>(m * 255.0f + 0.5f));
}

}  // namespace

void setup() {
  pinMode(kPinMotorDir, OUTPUT);
  pinMode(kPinMotorPwm, OUTPUT);
  analogWrite(kPinMotorPwm, 0);
  TCCR2B = (TCCR2B & 0xF8) | 0x01;  // 31 kHz PWM on pin 9: above hearing
  pinMode(kPinHxSck, OUTPUT);
  digitalWrite(kPinHxSck, LOW);
  pinMode(kPinHxDout, INPUT);
  pinMode(kPinEstop, INPUT_PULLUP);
  pinMode(kPinEncA, INPUT_PULLUP);
  pinMode(kPinEncB, INPUT_PULLUP);
  pinMode(kPinLed, OUTPUT);
  g_ab = static_cast<uint8_t>((digitalRead(kPinEncA) << 1) | digitalRead(kPinEncB));
  attachInterrupt(digitalPinToInterrupt(kPinEncA), encoder_isr, CHANGE);
  attachInterrupt(digitalPinToInterrupt(kPinEncB), encoder_isr, CHANGE);
  Serial.begin(115200);
  core.reset(micros(), encoder_counts());
}

void loop() {
  while (Serial.available() > 0) {
    uint8_t b = static_cast<uint8_t>(Serial.read());
    core.receive(&b, 1);
  }
  fcd::Inputs in;
  in.now_us = micros();
  in.encoder_counts = encoder_counts();
  in.estop = digitalRead(kPinEstop) == HIGH;
  in.load_raw = 0;
  in.load_ready = hx711_read(&in.load_raw);
  motor_write(core.step(in));

  // Never block in Serial.write: send what the TX buffer takes now.
  size_t room = static_cast<size_t>(Serial.availableForWrite());
  size_t n = core.tx_len() < room ? core.tx_len() : room;
  if (n > 0) {
    Serial.write(core.tx_data(), n);
    core.tx_consume(n);
  }
  // LED: off idle, on armed/active, fast blink in fault.
  uint8_t s = core.state();
  digitalWrite(kPinLed, s == fcd::kFault ? ((in.now_us >> 17) & 1) : (s != fcd::kIdle));
}
