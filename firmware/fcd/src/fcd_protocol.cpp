#include "fcd_protocol.h"

#include <string.h>

namespace fcd {

uint16_t crc16(const uint8_t* data, size_t n, uint16_t crc) {
  for (size_t i = 0; i < n; ++i) {
    crc ^= static_cast<uint16_t>(data[i]) << 8;
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                           : static_cast<uint16_t>(crc << 1);
    }
  }
  return crc;
}

size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* payload,
                    size_t payload_len, uint8_t* out, size_t cap) {
  if (payload_len > kMaxPayload || cap < kMaxFrame) return 0;
  uint8_t pkt[kMaxPacket];
  pkt[0] = type;
  put_u16(pkt + 1, seq);
  if (payload_len) memcpy(pkt + kHeaderLen, payload, payload_len);
  size_t n = kHeaderLen + payload_len;
  put_u16(pkt + n, crc16(pkt, n));
  n += kCrcLen;

  // COBS: each code byte gives the distance to the next zero (packets are
  // shorter than 254 bytes, so no 0xFF blocks occur).
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (pkt[i] == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = pkt[i];
      ++code;
    }
  }
  out[code_at] = code;
  out[o++] = 0;
  return o;
}

bool FrameDecoder::push(uint8_t byte, Packet* out) {
  if (byte != 0) {
    if (n_ < sizeof(buf_)) {
      buf_[n_++] = byte;
    } else {
      overflow_ = true;
    }
    return false;
  }
  size_t n = n_;
  bool overflow = overflow_;
  n_ = 0;
  overflow_ = false;
  if (n == 0) return false;  // back-to-back delimiters are idle filler
  if (overflow) {
    ++errors_;
    return false;
  }
  // Decode COBS in place: the output never outruns the input.
  size_t i = 0, o = 0;
  while (i < n) {
    uint8_t code = buf_[i++];
    if (code == 0 || i + code - 1 > n) {
      ++errors_;
      return false;
    }
    for (uint8_t k = 1; k < code; ++k) buf_[o++] = buf_[i++];
    if (code < 0xFF && i < n) buf_[o++] = 0;
  }
  if (o < kHeaderLen + kCrcLen) {
    ++errors_;
    return false;
  }
  size_t body = o - kCrcLen;
  if (crc16(buf_, body) != get_u16(buf_ + body)) {
    ++errors_;
    return false;
  }
  out->type = buf_[0];
  out->seq = get_u16(buf_ + 1);
  out->payload = buf_ + kHeaderLen;
  out->len = body - kHeaderLen;
  return true;
}

void put_u16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}

void put_u32(uint8_t* p, uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}

void put_f32(uint8_t* p, float v) {
  uint32_t u;
  memcpy(&u, &v, 4);
  put_u32(p, u);
}

uint16_t get_u16(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8));
}

uint32_t get_u32(const uint8_t* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(p[i]) << (8 * i);
  return v;
}

float get_f32(const uint8_t* p) {
  uint32_t u = get_u32(p);
  float v;
  memcpy(&v, &u, 4);
  return v;
}

}  // namespace fcd
