#pragma once
// Deterministic addresses for CGAL code that orders its containers by pointer.
//
// CGAL's mean-curvature-flow skeletonisation works on a Polyhedron_3 whose vertices and halfedges
// are allocated one by one, and keeps them in std::set / std::map keyed by handle, i.e. by
// address: which edge is collapsed first depends on where malloc put it, so the skeleton depended
// on what the process had allocated and freed before (the same mesh gave a different centerline
// after another case had run). Inside an ArenaScope, the allocator below takes those items from
// one reserved address range, handing out addresses in allocation order and reusing freed blocks
// last-in first-out: the addresses' order then depends only on the calls made inside the scope.

#include <cstddef>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

// Not included: this header comes before any CGAL header in the unit that defines CGAL_ALLOCATOR.
namespace CGAL {
template <class T>
class In_place_list_base;
}

namespace gwsim::geometry::detail {

/// One reserved, lazily committed address range; bump allocation with exact-size LIFO free lists.
class AddressOrderedArena {
 public:
  /// Reserves up to `reserve_bytes` of address space (less when the system refuses; pages are
  /// committed only when used). Never throws: without a reservation every request fails over.
  explicit AddressOrderedArena(std::size_t reserve_bytes);
  ~AddressOrderedArena();
  AddressOrderedArena(const AddressOrderedArena&) = delete;
  AddressOrderedArena& operator=(const AddressOrderedArena&) = delete;

  /// A block of `bytes` (16-byte aligned), or nullptr when the range is used up.
  void* allocate(std::size_t bytes) noexcept;
  /// Takes back a block from allocate(); false when `p` is not from this arena.
  bool deallocate(void* p, std::size_t bytes) noexcept;
  bool owns(const void* p) const noexcept { return base_ && p >= base_ && p < base_ + capacity_; }

  /// The arena the current thread's ArenaScope installed, or nullptr.
  static AddressOrderedArena* current() noexcept;

 private:
  friend class ArenaScope;
  static std::size_t rounded(std::size_t bytes) noexcept { return (bytes + 15) / 16 * 16; }

  char* base_ = nullptr;
  std::size_t capacity_ = 0;
  std::size_t used_ = 0;
  std::vector<std::pair<std::size_t, void*>> free_heads_;  // (block size, head of its free list)
};

/// Installs an arena for the current thread for the scope's lifetime. Everything allocated from
/// it must be freed before the scope ends.
class ArenaScope {
 public:
  explicit ArenaScope(AddressOrderedArena& arena) noexcept;
  ~ArenaScope();
  ArenaScope(const ArenaScope&) = delete;
  ArenaScope& operator=(const ArenaScope&) = delete;

 private:
  AddressOrderedArena* previous_;
};

template <class T>
struct IsHalfedgeDsItem : std::is_base_of<CGAL::In_place_list_base<T>, T> {};
template <class A, class B>
struct IsHalfedgeDsItem<std::pair<A, B>> : IsHalfedgeDsItem<A> {};  // HalfedgeDS_list's halfedge pairs

/// CGAL_ALLOCATOR for the skeleton's translation unit: halfedge-data-structure items (vertices,
/// halfedge pairs, faces) come from the current arena; everything else, and everything outside an
/// ArenaScope, from operator new exactly like std::allocator.
template <class T>
struct ArenaAllocator {
  using value_type = T;
  template <class U>
  struct rebind {
    using other = ArenaAllocator<U>;
  };

  ArenaAllocator() noexcept = default;
  template <class U>
  ArenaAllocator(const ArenaAllocator<U>&) noexcept {}

  T* allocate(std::size_t n) {
    if constexpr (IsHalfedgeDsItem<T>::value) {
      if (AddressOrderedArena* arena = AddressOrderedArena::current())
        if (void* p = arena->allocate(n * sizeof(T))) return static_cast<T*>(p);
    }
    return static_cast<T*>(::operator new(n * sizeof(T)));
  }
  void deallocate(T* p, std::size_t n) noexcept {
    if constexpr (IsHalfedgeDsItem<T>::value) {
      if (AddressOrderedArena* arena = AddressOrderedArena::current())
        if (arena->deallocate(p, n * sizeof(T))) return;
    }
    ::operator delete(p);
  }
  // In_place_list calls these as members when CGAL_USE_ALLOCATOR_CONSTRUCT_DESTROY is set.
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <class U>
  void destroy(U* p) {
    p->~U();
  }

  friend bool operator==(const ArenaAllocator&, const ArenaAllocator&) noexcept { return true; }
  friend bool operator!=(const ArenaAllocator&, const ArenaAllocator&) noexcept { return false; }
};

}  // namespace gwsim::geometry::detail
