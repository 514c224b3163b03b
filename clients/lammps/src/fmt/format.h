/* Declarations-only stand-in for LAMMPS' bundled {fmt} (fmt 7, namespace fmt::v7_lmp).

   Debian 12's liblammps-dev ships headers (pointers.h, utils.h, error.h) that include
   "fmt/format.h", but not that header. They use four fmt names, all inside templates
   (Error::all/one/warning/message and utils::logmesg with a format string and arguments)
   or in declarations of members that fix roughcharge never calls. This header declares
   those names, in the library's own namespace so any mangled name would match, and makes
   every instantiation of the formatting templates a compile-time error: the fix calls only
   the std::string overloads (Error::all(file, line, const std::string &) ...), which need
   no fmt at all. */
#ifndef ROUGHCHARGE_LAMMPS_FMT_SHIM_H
#define ROUGHCHARGE_LAMMPS_FMT_SHIM_H

namespace fmt {
inline namespace v7_lmp {

class string_view;
class format_args;

template <typename... T> struct roughcharge_no_fmt {
  static const bool value = false;
};

// Any use of LAMMPS' formatting overloads from this client is refused at compile time.
template <typename... Args, typename S, typename... A>
int make_args_checked(const S &, const A &...) {
  static_assert(roughcharge_no_fmt<S, Args...>::value,
                "fix roughcharge: pass messages as std::string (no fmt in Debian's liblammps-dev)");
  return 0;
}

template <typename... A> void print(const A &...) {
  static_assert(roughcharge_no_fmt<A...>::value, "fmt::print is not available");
}

}  // namespace v7_lmp
}  // namespace fmt

#endif
