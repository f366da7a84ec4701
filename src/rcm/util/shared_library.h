// Loading a shared library of this project at run time (dlopen), with errors
// that name the file and the loader's reason. rcm_cv loads rcm_learned this
// way and `rcm` its LibTorch commands, so that neither links LibTorch
// (src/rcm/CMakeLists.txt says why). Link ${CMAKE_DL_LIBS}.
#pragma once

#include <dlfcn.h>

#include <filesystem>
#include <string>
#include <system_error>

#include "rcm/util/check.h"

namespace rcm {

// The folder of the shared library that holds `address` (a function or object
// of it), from the dynamic loader's record of where it was loaded from.
inline std::string FolderOfSharedLibrary(const void* address) {
  Dl_info info{};
  RCM_CHECK(dladdr(address, &info) != 0 && info.dli_fname != nullptr,
            "cannot tell which file this code was loaded from");
  return std::filesystem::path(info.dli_fname).parent_path().string();
}

// The folder of this process's executable (/proc/self/exe).
inline std::string FolderOfExecutable() {
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  RCM_CHECK(!ec, "cannot read /proc/self/exe: ", ec.message());
  return exe.parent_path().string();
}

// dlopen(folder/file): the library's handle, for the life of the process (a
// library already loaded, e.g. linked by the program, is returned as it is).
// `what` says what the library holds, for the error: "rcm: error: cannot load
// RCM's LibTorch matchers from /x/lib/librcm_learned.so: <reason>".
inline void* OpenSharedLibrary(const std::string& folder, const std::string& file,
                               const std::string& what) {
  const std::string path = (std::filesystem::path(folder) / file).string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    RCM_THROW("cannot load ", what, ": ", path,
              " does not exist (it is built with rcm; was it "
              "moved without the files beside it?)");
  }
  void* handle = dlopen(path.c_str(), RTLD_LAZY | RTLD_LOCAL);
  if (handle == nullptr) {
    const char* reason = dlerror();
    RCM_THROW("cannot load ", what, " from ", path, ": ", reason != nullptr ? reason : "unknown");
  }
  return handle;
}

// The address of `symbol` in a library OpenSharedLibrary returned.
inline void* SharedLibrarySymbol(void* handle, const std::string& file, const char* symbol) {
  dlerror();
  void* address = dlsym(handle, symbol);
  RCM_CHECK(address != nullptr, file, " has no symbol ", symbol,
            " (a library from another build of rcm?)");
  return address;
}

}  // namespace rcm
