/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/stable_deref_trait-c1547c097d9d73e2.d: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/stable_deref_trait-1.2.1/src/lib.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libstable_deref_trait-c1547c097d9d73e2.rlib: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/stable_deref_trait-1.2.1/src/lib.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libstable_deref_trait-c1547c097d9d73e2.rmeta: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/stable_deref_trait-1.2.1/src/lib.rs

/root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/stable_deref_trait-1.2.1/src/lib.rs:
