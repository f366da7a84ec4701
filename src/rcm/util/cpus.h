// How many CPUs this process may run on, for the tools' default thread count.
// LibTorch's own default is one thread per physical core as its cpuinfo
// counts them, which can be fewer than the CPUs there are: 1 on this
// project's 2-core virtual machine, where `rcm match` then ran RCM at half
// its speed.
#pragma once

#include <thread>

#if defined(__linux__)
#include <sched.h>
#endif

namespace rcm {

// The CPUs in this process's affinity mask (taskset, a container's cpuset),
// else std::thread::hardware_concurrency(); at least 1.
inline int CpusAvailable() {
#if defined(__linux__)
  cpu_set_t set;
  CPU_ZERO(&set);
  if (sched_getaffinity(0, sizeof set, &set) == 0) {
    const int n = CPU_COUNT(&set);
    if (n > 0) return n;
  }
#endif
  const unsigned n = std::thread::hardware_concurrency();
  return n > 0 ? static_cast<int>(n) : 1;
}

// A tool's --threads value: as given, or one per CPU available for 0.
inline int ThreadsOrAllCpus(int threads) { return threads > 0 ? threads : CpusAvailable(); }

}  // namespace rcm
