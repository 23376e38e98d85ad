// Exception guard for the C++ side of the bridges.
//
// cxx turns only std::exception into a Rust Err, so everything else a library can
// throw (TetGen throws plain ints) is rethrown here as std::runtime_error with a
// message that says what went wrong.
#pragma once

#include <stdexcept>
#include <string>

namespace tomomesh {

template <typename F, typename Describe>
auto guarded(const char *what, F &&body, Describe &&describe_int) -> decltype(body()) {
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
