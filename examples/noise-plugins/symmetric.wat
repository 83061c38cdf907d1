;; Symmetric noise (method §2) written against the raw usn ABI v1 (wasm-noise/ABI.md), no SDK.
;; Same algorithm and counter-based generator as the Rust example plugin, so it returns
;; exactly the same noisy actions:
;;   for sample g: rng = SampleRng(seed, g); if rng.next_f64() < ε { other_than(a) } else { a }
;; Load it directly (the host compiles WAT text too):
;;   usn noise inspect examples/noise-plugins/symmetric.wat --actions 4 --state-dim 8 --epsilon 0.3
(module
  (memory (export "memory") 2)
  (global $heap (mut i32) (i32.const 1024))
  (global $actions (mut i32) (i32.const 0))
  (global $epsilon (mut f64) (f64.const 0))
  (global $seed (mut i64) (i64.const 0))
  (global $state (mut i64) (i64.const 0))

  (func (export "usn_abi_version") (result i32) (i32.const 1))

  ;; A bump allocator: 8-byte aligned blocks, never freed (one instance per noise instance).
  (func (export "usn_alloc") (param $len i32) (result i32)
    (local $p i32)
    (local.set $p (global.get $heap))
    (global.set $heap (i32.and (i32.add (i32.add (local.get $p) (local.get $len)) (i32.const 7)) (i32.const -8)))
    (if (i32.gt_u (global.get $heap) (i32.mul (memory.size) (i32.const 65536)))
      (then (drop (memory.grow (i32.add (i32.div_u (i32.sub (global.get $heap) (i32.mul (memory.size) (i32.const 65536))) (i32.const 65536)) (i32.const 1))))))
    (local.get $p))

  (func (export "usn_init") (param $k i32) (param $d i32) (param $eps f32) (param $seed i64) (param $cfg i32) (param $len i32) (result i32)
    (global.set $actions (local.get $k))
    (global.set $epsilon (f64.promote_f32 (local.get $eps)))
    (global.set $seed (local.get $seed))
    (i32.const 0))

  ;; SplitMix64's mixer.
  (func $mix (param $z i64) (result i64)
    (local.set $z (i64.mul (i64.xor (local.get $z) (i64.shr_u (local.get $z) (i64.const 30))) (i64.const 0xbf58476d1ce4e5b9)))
    (local.set $z (i64.mul (i64.xor (local.get $z) (i64.shr_u (local.get $z) (i64.const 27))) (i64.const 0x94d049bb133111eb)))
    (i64.xor (local.get $z) (i64.shr_u (local.get $z) (i64.const 31))))

  (func $next (result i64)
    (global.set $state (i64.add (global.get $state) (i64.const 0x9e3779b97f4a7c15)))
    (call $mix (global.get $state)))

  ;; Uniform in 0..n without modulo bias (Lemire's method with rejection).
  (func $below (param $n i32) (result i32)
    (local $threshold i32) (local $m i64)
    (local.set $threshold (i32.rem_u (i32.sub (i32.const 0) (local.get $n)) (local.get $n)))
    (loop $again
      (local.set $m (i64.mul (i64.shr_u (call $next) (i64.const 32)) (i64.extend_i32_u (local.get $n))))
      (br_if $again (i32.lt_u (i32.wrap_i64 (local.get $m)) (local.get $threshold))))
    (i32.wrap_i64 (i64.shr_u (local.get $m) (i64.const 32))))

  (func (export "usn_noise_batch") (param $states i32) (param $n i32) (param $d i32) (param $acts i32) (param $out i32) (param $first i64) (result i32)
    (local $j i32) (local $a i32) (local $r i32) (local $u f64)
    (block $done
      (loop $each
        (br_if $done (i32.ge_u (local.get $j) (local.get $n)))
        ;; rng = SampleRng::new(seed, first + j)
        (global.set $state
          (call $mix (i64.xor (global.get $seed)
            (call $mix (i64.mul (i64.add (i64.add (local.get $first) (i64.extend_i32_u (local.get $j))) (i64.const 0x9e3779b97f4a7c15)) (i64.const 0x9e3779b97f4a7c15))))))
        (local.set $a (i32.load (i32.add (local.get $acts) (i32.shl (local.get $j) (i32.const 2)))))
        (local.set $u (f64.mul (f64.convert_i64_u (i64.shr_u (call $next) (i64.const 11))) (f64.const 0x1p-53)))
        (if (f64.lt (local.get $u) (global.get $epsilon))
          (then
            (local.set $r (call $below (i32.sub (global.get $actions) (i32.const 1))))
            (if (i32.ge_u (local.get $r) (local.get $a)) (then (local.set $r (i32.add (local.get $r) (i32.const 1)))))
            (local.set $a (local.get $r))))
        (i32.store (i32.add (local.get $out) (i32.shl (local.get $j) (i32.const 2))) (local.get $a))
        (local.set $j (i32.add (local.get $j) (i32.const 1)))
        (br $each)))
    (i32.const 0))
)
