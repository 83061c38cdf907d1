//! Seed derivation. Every random number generator in a run is derived from the recipe's
//! master seed and the coordinates of what it serves (trial, noise kind, ε, method, seed), so
//! results never depend on the order or the thread in which trials run.

use rand::SeedableRng;

/// The generator used everywhere in usn (fast, portable, reproducible across platforms).
pub type Rng = rand_chacha::ChaCha8Rng;

/// Derive a 64-bit seed from a base seed and a path of coordinates.
///
/// Stable across platforms and releases: FNV-1a over the base seed's bytes and each part
/// (with a separator), finished with the SplitMix64 mixer.
pub fn derive_seed(base: u64, path: &[&str]) -> u64 {
    const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const FNV_PRIME: u64 = 0x0100_0000_01b3;
    let mut h = FNV_OFFSET;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(FNV_PRIME);
        }
    };
    eat(&base.to_le_bytes());
    for part in path {
        eat(&[0x1f]);
        eat(part.as_bytes());
    }
    splitmix64(h)
}

/// The SplitMix64 finaliser: a bijective mixer of 64-bit values.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A generator seeded with `seed`.
pub fn rng_from(seed: u64) -> Rng {
    Rng::seed_from_u64(seed)
}

/// A generator seeded from `base` and a coordinate path (see [`derive_seed`]).
pub fn derived_rng(base: u64, path: &[&str]) -> Rng {
    rng_from(derive_seed(base, path))
}

/// Draw uniformly among `0..num_actions` except `action` (a symmetric flip, or USN's
/// complementary action `ā ∈ A \ {ã}`).
pub fn uniform_other(rng: &mut impl rand::Rng, action: u32, num_actions: usize) -> u32 {
    let r = rng.gen_range(0..num_actions as u32 - 1);
    if r >= action {
        r + 1
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivation_is_stable_and_sensitive_to_every_coordinate() {
        let a = derive_seed(7, &["noise", "symmetric", "0.2"]);
        assert_eq!(a, derive_seed(7, &["noise", "symmetric", "0.2"]));
        assert_ne!(a, derive_seed(8, &["noise", "symmetric", "0.2"]));
        assert_ne!(a, derive_seed(7, &["noise", "symmetric", "0.3"]));
        // The separator keeps ["ab","c"] and ["a","bc"] apart.
        assert_ne!(derive_seed(0, &["ab", "c"]), derive_seed(0, &["a", "bc"]));
        // Pinned value: changing the derivation silently would change every published number.
        assert_eq!(derive_seed(0, &[]), 6_603_144_262_649_002_859);
    }

    #[test]
    fn uniform_other_never_returns_the_action_and_covers_the_rest() {
        let mut rng = rng_from(1);
        let mut seen = [0usize; 4];
        for _ in 0..4000 {
            seen[uniform_other(&mut rng, 2, 4) as usize] += 1;
        }
        assert_eq!(seen[2], 0);
        assert!(
            seen.iter()
                .enumerate()
                .all(|(i, &c)| i == 2 || (1200..1470).contains(&c)),
            "{seen:?}"
        );
    }
}
