/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/byteorder-25dc23e55567692e.d: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/byteorder-1.5.1/src/lib.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libbyteorder-25dc23e55567692e.rlib: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/byteorder-1.5.1/src/lib.rs

/work/wt/i15/mvc-wasm/mvc-wasm/target/o2/wasm32-unknown-unknown/release/deps/libbyteorder-25dc23e55567692e.rmeta: /root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/byteorder-1.5.1/src/lib.rs

/root/.cargo/registry/src/index.crates.io-1949cf8c6b5b557f/byteorder-1.5.1/src/lib.rs:
