/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/mvc_infer-fb83b6c348640adf.d: /work/wt/i15/mvc-infer/src/lib.rs /work/wt/i15/mvc-infer/src/arch.rs /work/wt/i15/mvc-infer/src/arena.rs /work/wt/i15/mvc-infer/src/consistency.rs /work/wt/i15/mvc-infer/src/consistency_fixed.rs /work/wt/i15/mvc-infer/src/error.rs /work/wt/i15/mvc-infer/src/forward.rs /work/wt/i15/mvc-infer/src/geometry.rs /work/wt/i15/mvc-infer/src/grid.rs /work/wt/i15/mvc-infer/src/kernels/mod.rs /work/wt/i15/mvc-infer/src/kernels/check.rs /work/wt/i15/mvc-infer/src/kernels/dot.rs /work/wt/i15/mvc-infer/src/kernels/f32.rs /work/wt/i15/mvc-infer/src/kernels/int8.rs /work/wt/i15/mvc-infer/src/kernels/lut.rs /work/wt/i15/mvc-infer/src/kernels/planar.rs /work/wt/i15/mvc-infer/src/kernels/wasm.rs /work/wt/i15/mvc-infer/src/math.rs /work/wt/i15/mvc-infer/src/model/mod.rs /work/wt/i15/mvc-infer/src/model/config.rs /work/wt/i15/mvc-infer/src/model/crc.rs /work/wt/i15/mvc-infer/src/model/format.rs /work/wt/i15/mvc-infer/src/model/layout.rs /work/wt/i15/mvc-infer/src/model/validate.rs /work/wt/i15/mvc-infer/src/pose.rs /work/wt/i15/mvc-infer/src/pose_head.rs /work/wt/i15/mvc-infer/src/refine.rs /work/wt/i15/mvc-infer/src/shape.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libmvc_infer-fb83b6c348640adf.rlib: /work/wt/i15/mvc-infer/src/lib.rs /work/wt/i15/mvc-infer/src/arch.rs /work/wt/i15/mvc-infer/src/arena.rs /work/wt/i15/mvc-infer/src/consistency.rs /work/wt/i15/mvc-infer/src/consistency_fixed.rs /work/wt/i15/mvc-infer/src/error.rs /work/wt/i15/mvc-infer/src/forward.rs /work/wt/i15/mvc-infer/src/geometry.rs /work/wt/i15/mvc-infer/src/grid.rs /work/wt/i15/mvc-infer/src/kernels/mod.rs /work/wt/i15/mvc-infer/src/kernels/check.rs /work/wt/i15/mvc-infer/src/kernels/dot.rs /work/wt/i15/mvc-infer/src/kernels/f32.rs /work/wt/i15/mvc-infer/src/kernels/int8.rs /work/wt/i15/mvc-infer/src/kernels/lut.rs /work/wt/i15/mvc-infer/src/kernels/planar.rs /work/wt/i15/mvc-infer/src/kernels/wasm.rs /work/wt/i15/mvc-infer/src/math.rs /work/wt/i15/mvc-infer/src/model/mod.rs /work/wt/i15/mvc-infer/src/model/config.rs /work/wt/i15/mvc-infer/src/model/crc.rs /work/wt/i15/mvc-infer/src/model/format.rs /work/wt/i15/mvc-infer/src/model/layout.rs /work/wt/i15/mvc-infer/src/model/validate.rs /work/wt/i15/mvc-infer/src/pose.rs /work/wt/i15/mvc-infer/src/pose_head.rs /work/wt/i15/mvc-infer/src/refine.rs /work/wt/i15/mvc-infer/src/shape.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libmvc_infer-fb83b6c348640adf.rmeta: /work/wt/i15/mvc-infer/src/lib.rs /work/wt/i15/mvc-infer/src/arch.rs /work/wt/i15/mvc-infer/src/arena.rs /work/wt/i15/mvc-infer/src/consistency.rs /work/wt/i15/mvc-infer/src/consistency_fixed.rs /work/wt/i15/mvc-infer/src/error.rs /work/wt/i15/mvc-infer/src/forward.rs /work/wt/i15/mvc-infer/src/geometry.rs /work/wt/i15/mvc-infer/src/grid.rs /work/wt/i15/mvc-infer/src/kernels/mod.rs /work/wt/i15/mvc-infer/src/kernels/check.rs /work/wt/i15/mvc-infer/src/kernels/dot.rs /work/wt/i15/mvc-infer/src/kernels/f32.rs /work/wt/i15/mvc-infer/src/kernels/int8.rs /work/wt/i15/mvc-infer/src/kernels/lut.rs /work/wt/i15/mvc-infer/src/kernels/planar.rs /work/wt/i15/mvc-infer/src/kernels/wasm.rs /work/wt/i15/mvc-infer/src/math.rs /work/wt/i15/mvc-infer/src/model/mod.rs /work/wt/i15/mvc-infer/src/model/config.rs /work/wt/i15/mvc-infer/src/model/crc.rs /work/wt/i15/mvc-infer/src/model/format.rs /work/wt/i15/mvc-infer/src/model/layout.rs /work/wt/i15/mvc-infer/src/model/validate.rs /work/wt/i15/mvc-infer/src/pose.rs /work/wt/i15/mvc-infer/src/pose_head.rs /work/wt/i15/mvc-infer/src/refine.rs /work/wt/i15/mvc-infer/src/shape.rs

/work/wt/i15/mvc-infer/src/lib.rs:
/work/wt/i15/mvc-infer/src/arch.rs:
/work/wt/i15/mvc-infer/src/arena.rs:
/work/wt/i15/mvc-infer/src/consistency.rs:
/work/wt/i15/mvc-infer/src/consistency_fixed.rs:
/work/wt/i15/mvc-infer/src/error.rs:
/work/wt/i15/mvc-infer/src/forward.rs:
/work/wt/i15/mvc-infer/src/geometry.rs:
/work/wt/i15/mvc-infer/src/grid.rs:
/work/wt/i15/mvc-infer/src/kernels/mod.rs:
/work/wt/i15/mvc-infer/src/kernels/check.rs:
/work/wt/i15/mvc-infer/src/kernels/dot.rs:
/work/wt/i15/mvc-infer/src/kernels/f32.rs:
/work/wt/i15/mvc-infer/src/kernels/int8.rs:
/work/wt/i15/mvc-infer/src/kernels/lut.rs:
/work/wt/i15/mvc-infer/src/kernels/planar.rs:
/work/wt/i15/mvc-infer/src/kernels/wasm.rs:
/work/wt/i15/mvc-infer/src/math.rs:
/work/wt/i15/mvc-infer/src/model/mod.rs:
/work/wt/i15/mvc-infer/src/model/config.rs:
/work/wt/i15/mvc-infer/src/model/crc.rs:
/work/wt/i15/mvc-infer/src/model/format.rs:
/work/wt/i15/mvc-infer/src/model/layout.rs:
/work/wt/i15/mvc-infer/src/model/validate.rs:
/work/wt/i15/mvc-infer/src/pose.rs:
/work/wt/i15/mvc-infer/src/pose_head.rs:
/work/wt/i15/mvc-infer/src/refine.rs:
/work/wt/i15/mvc-infer/src/shape.rs:
