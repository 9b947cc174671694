// FCD serial protocol: COBS-framed packets with CRC-16/CCITT-FALSE.
//
// On the wire each packet is COBS(type u8 | seq u16 | payload | crc u16) 0x00.
// All multi-byte fields are little-endian; floats are IEEE-754 binary32.
// The CRC covers type, seq and payload. The 0x00 delimiter lets a receiver
// resynchronise after any garbage: it drops bytes up to the next zero.
#ifndef FCD_PROTOCOL_H
#define FCD_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

namespace fcd {

// Host -> device.
enum MsgType : uint8_t {
  kMsgPing = 0x01,      // heartbeat, no payload
  kMsgArm = 0x02,       // no payload
  kMsgDisarm = 0x03,    // no payload; also clears a fault once its cause is gone
  kMsgSetForce = 0x04,  // f32 setpoint [N]
  kMsgTare = 0x05,      // no payload; zero the load cell (IDLE only)
  kMsgHold = 0x06,      // u8 1 = lock the reel, 0 = resume the force loop
  // Device -> host.
  kMsgTelemetry = 0x81,
};

enum CmdResult : uint8_t {
  kResultOk = 0,
  kResultBadState = 1,   // command not allowed in the current state
  kResultBadValue = 2,   // payload out of range (NaN, negative, too large)
  kResultEstop = 3,      // refused because the e-stop is active
  kResultUnknown = 4,    // unknown message type
  kResultBadLength = 5,  // payload length does not match the type
  kResultNoSensor = 6,   // no load-cell sample yet
};

const size_t kMaxPayload = 40;
const size_t kHeaderLen = 3;  // type + seq
const size_t kCrcLen = 2;
const size_t kMaxPacket = kHeaderLen + kMaxPayload + kCrcLen;
// COBS adds one byte per 254 plus the delimiter.
const size_t kMaxFrame = kMaxPacket + 2;
const size_t kTelemetryLen = 34;

// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no xorout.
uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc = 0xFFFF);

// Encodes one packet into out (cap >= kMaxFrame), delimiter included.
// Returns the frame length, or 0 if the payload is too long.
size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* payload,
                    size_t payload_len, uint8_t* out, size_t cap);

struct Packet {
  uint8_t type;
  uint16_t seq;
  const uint8_t* payload;  // points into the decoder's buffer
  size_t len;
};

// Streaming decoder: feed bytes one at a time; returns true when a packet with
// a valid CRC is complete (valid until the next push). Counts rejected frames.
class FrameDecoder {
 public:
  FrameDecoder() : n_(0), overflow_(false), errors_(0) {}
  bool push(uint8_t byte, Packet* out);
  uint16_t errors() const { return errors_; }

 private:
  uint8_t buf_[kMaxFrame];
  size_t n_;
  bool overflow_;
  uint16_t errors_;
};

// Little-endian field helpers shared by the core and the tests.
void put_u16(uint8_t* p, uint16_t v);
void put_u32(uint8_t* p, uint32_t v);
void put_f32(uint8_t* p, float v);
uint16_t get_u16(const uint8_t* p);
uint32_t get_u32(const uint8_t* p);
float get_f32(const uint8_t* p);

}  // namespace fcd

#endif  // FCD_PROTOCOL_H
