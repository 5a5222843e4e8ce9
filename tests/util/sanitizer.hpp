#pragma once
// Whether this test binary was built under a sanitizer (scripts/test.sh --sanitize): there, wall
// time runs several times slower than the paced clients expect, and resident memory includes
// ASan's shadow and quarantine, so figures of the program's own speed and memory do not hold.
namespace pr::test {

constexpr bool under_sanitizer() {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  return true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
  return true;
#else
  return false;
#endif
#else
  return false;
#endif
}

}  // namespace pr::test
