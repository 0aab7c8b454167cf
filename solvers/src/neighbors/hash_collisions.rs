//! How full the compact hash table is: the occupied cells that share their bucket with
//! another cell (a lookup of either walks past the other).

use adasph_runtime::kernel;

/// 1 for a cell whose hash equals its neighbour's in the hash-sorted cell list.
#[kernel(reduce = sum)]
pub fn hash_collision_count(hash: Array<u32>) -> u32 {
    let mut shared = false;
    if i > 0 {
        if hash[i - 1] == hash[i] {
            shared = true;
        }
    }
    if i + 1 < particle_count() {
        if hash[i + 1] == hash[i] {
            shared = true;
        }
    }
    select(shared, 1u32, 0u32)
}
