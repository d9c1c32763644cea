#include "address_ordered_arena.h"

#include <sys/mman.h>

namespace gwsim::geometry::detail {
namespace {
thread_local AddressOrderedArena* current_arena = nullptr;
}

AddressOrderedArena::AddressOrderedArena(std::size_t reserve_bytes) {
  // MAP_NORESERVE: address space only; a strict-overcommit system may still refuse, so halve.
  for (std::size_t bytes = rounded(reserve_bytes); bytes >= (std::size_t{64} << 20); bytes /= 2) {
    void* p = ::mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
    if (p != MAP_FAILED) {
      base_ = static_cast<char*>(p);
      capacity_ = bytes;
      return;
    }
  }
}

AddressOrderedArena::~AddressOrderedArena() {
  if (base_) ::munmap(base_, capacity_);
}

void* AddressOrderedArena::allocate(std::size_t bytes) noexcept {
  const std::size_t size = rounded(bytes);
  for (auto& [block, head] : free_heads_)
    if (block == size && head) {
      void* p = head;
      head = *static_cast<void**>(p);
      return p;
    }
  if (capacity_ - used_ < size) return nullptr;
  void* p = base_ + used_;
  used_ += size;
  return p;
}

bool AddressOrderedArena::deallocate(void* p, std::size_t bytes) noexcept {
  if (!owns(p)) return false;
  const std::size_t size = rounded(bytes);
  for (auto& [block, head] : free_heads_)
    if (block == size) {
      *static_cast<void**>(p) = head;
      head = p;
      return true;
    }
  *static_cast<void**>(p) = nullptr;
  try {
    free_heads_.emplace_back(size, p);
  } catch (...) {
    // Out of memory for the list's bookkeeping: the block stays unused, which is harmless.
  }
  return true;
}

AddressOrderedArena* AddressOrderedArena::current() noexcept { return current_arena; }

ArenaScope::ArenaScope(AddressOrderedArena& arena) noexcept : previous_(current_arena) { current_arena = &arena; }
ArenaScope::~ArenaScope() { current_arena = previous_; }

}  // namespace gwsim::geometry::detail
