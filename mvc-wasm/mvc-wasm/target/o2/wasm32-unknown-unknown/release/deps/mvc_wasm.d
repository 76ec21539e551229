/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/mvc_wasm.d: src/lib.rs src/mem.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/mvc_wasm.wasm: src/lib.rs src/mem.rs

src/lib.rs:
src/mem.rs:
