// A minimal test harness: TEST(name) { CHECK(cond); } and run_all() which
// prints "N passed, M failed" and returns the process exit status.
#ifndef TINY_TEST_H
#define TINY_TEST_H

#include <cstdio>

namespace tiny {

struct Case {
  const char* name;
  void (*fn)();
  Case* next;
};

inline Case*& head() {
  static Case* h = nullptr;
  return h;
}
inline bool& current_failed() {
  static bool f = false;
  return f;
}

struct Register {
  Register(Case* c) {
    // Append so tests run in file order.
    Case** p = &head();
    while (*p) p = &(*p)->next;
    *p = c;
  }
};

inline int run_all() {
  int passed = 0, failed = 0;
  for (Case* c = head(); c; c = c->next) {
    current_failed() = false;
    c->fn();
    if (current_failed()) {
      ++failed;
      std::printf("FAIL %s\n", c->name);
    } else {
      ++passed;
    }
  }
  std::printf("%d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}

}  // namespace tiny

#define TEST(name)                                           \
  static void name();                                        \
  static tiny::Case name##_case = {#name, name, nullptr};    \
  static tiny::Register name##_reg(&name##_case);            \
  static void name()

#define CHECK(cond)                                                        \
  do {                                                                     \
    if (!(cond)) {                                                         \
      std::printf("  %s:%d: CHECK(%s) failed\n", __FILE__, __LINE__, #cond); \
      tiny::current_failed() = true;                                       \
    }                                                                      \
  } while (0)

#define CHECK_NEAR(a, b, tol) CHECK(((a) - (b)) <= (tol) && ((b) - (a)) <= (tol))

#endif  // TINY_TEST_H
