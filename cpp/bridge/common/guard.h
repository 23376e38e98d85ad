// Exception guard for the C++ side of the bridges.
//
// cxx turns only std::exception into a Rust Err, so everything else a library can
// throw (TetGen throws plain ints) is rethrown here as std::runtime_error with a
// message that says what went wrong.
#pragma once

#include <unistd.h>

#include <new>
#include <stdexcept>
#include <string>

namespace tomomesh {

// Writes the marker the Rust side looks for in the child's log (isolate's
// OUT_OF_MEMORY_MARKER) before the allocation's bad_alloc unwinds: Debian's TetGen
// frees its memory twice on the way and may die of it before any message gets out.
inline void report_out_of_memory() {
  static const char marker[] = "\ntomomesh: out of memory\n";
  ssize_t written = write(2, marker, sizeof marker - 1);
  (void)written;
  std::set_new_handler(nullptr);
  throw std::bad_alloc();
}

template <typename F, typename Describe>
auto guarded(const char *what, F &&body, Describe &&describe_int) -> decltype(body()) {
  std::set_new_handler(report_out_of_memory);
  try {
    return body();
  } catch (const std::bad_alloc &) {
    throw std::runtime_error(std::string(what) + ": out of memory");
  } catch (const std::exception &e) {
    throw std::runtime_error(std::string(what) + ": " + e.what());
  } catch (int code) {
    throw std::runtime_error(std::string(what) + ": " + describe_int(code));
  } catch (...) {
    throw std::runtime_error(std::string(what) + ": unknown C++ exception");
  }
}

}  // namespace tomomesh
