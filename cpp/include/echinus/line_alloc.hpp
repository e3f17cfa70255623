// Python twin: none (the World's per-leg buffers; echinus.sim.world.BatchWorld steps them on threads).
// echinus/line_alloc.hpp -- an allocator of whole, aligned cache lines for the arrays of a world.
#pragma once

#include <cstddef>
#include <new>
#include <vector>

namespace echinus {

// Allocator for a world's per-leg arrays: 64-byte aligned and a whole number of cache lines, so two
// worlds stepped on two threads never write the same line. With plain new, the last array of one world
// and the first of the next shared lines and a two-thread batch lost ~15 % to false sharing.
template <class T>
struct LineAlloc {
    using value_type = T;
    LineAlloc() = default;
    template <class U>
    LineAlloc(const LineAlloc<U>&) {}
    T* allocate(std::size_t n) {
        const std::size_t bytes = (n * sizeof(T) + 63) / 64 * 64;
        return static_cast<T*>(::operator new(bytes == 0 ? 64 : bytes, std::align_val_t(64)));
    }
    void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(64)); }
    friend bool operator==(const LineAlloc&, const LineAlloc&) { return true; }
    friend bool operator!=(const LineAlloc&, const LineAlloc&) { return false; }
};
template <class T>
using LineVec = std::vector<T, LineAlloc<T>>;

}  // namespace echinus
