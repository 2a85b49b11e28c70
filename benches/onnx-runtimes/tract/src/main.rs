//! tract: decisions of /tmp/onnx/mlp64x5.onnx (make_model.py) against onnxruntime's, and one
//! decision timed in a loop.

use std::time::Instant;
use tract_onnx::prelude::*;

fn main() -> TractResult<()> {
    let bytes = std::fs::read("/tmp/onnx/mlp64x5.onnx")?;
    let xs: Vec<f32> = std::fs::read("/tmp/onnx/x.f32")?.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let ys: Vec<f32> = std::fs::read("/tmp/onnx/y.f32")?.chunks(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
    let t0 = Instant::now();
    let model = tract_onnx::onnx()
        .model_for_read(&mut bytes.as_slice())?
        .with_input_fact(0, f32::fact([1, 23]).into())?
        .into_optimized()?
        .into_runnable()?;
    println!("load+optimize {:?}", t0.elapsed());
    let mut state = model.spawn()?;
    let mut maxdiff = 0f32;
    let mut agree = 0;
    for i in 0..1000 {
        let input = Tensor::from_shape(&[1, 23], &xs[i * 23..(i + 1) * 23])?;
        let out = state.run(tvec!(input.into()))?;
        let v = out[0].try_as_plain_ram()?.as_slice::<f32>()?;
        let want = &ys[i * 4..(i + 1) * 4];
        for k in 0..4 { maxdiff = maxdiff.max((v[k] - want[k]).abs()); }
        let am = |s: &[f32]| (0..4).max_by(|&a, &b| s[a].partial_cmp(&s[b]).unwrap()).unwrap();
        if am(v) == am(want) { agree += 1; }
    }
    println!("max |diff| {maxdiff:e}, argmax agree {agree}/1000");
    let n = 200_000;
    let t = Instant::now();
    let mut sink = 0f32;
    for i in 0..n {
        let j = i % 1000;
        let input = Tensor::from_shape(&[1, 23], &xs[j * 23..(j + 1) * 23])?;
        let out = state.run(tvec!(input.into()))?;
        sink += out[0].try_as_plain_ram()?.as_slice::<f32>()?[0];
    }
    println!("tract decision (spawned state): {:.2} us  ({sink})", t.elapsed().as_secs_f64() * 1e6 / n as f64);
    let t = Instant::now();
    for i in 0..n / 4 {
        let j = i % 1000;
        let input = Tensor::from_shape(&[1, 23], &xs[j * 23..(j + 1) * 23])?;
        let out = model.run(tvec!(input.into()))?;
        sink += out[0].try_as_plain_ram()?.as_slice::<f32>()?[0];
    }
    println!("tract decision (model.run): {:.2} us", t.elapsed().as_secs_f64() * 1e6 / (n / 4) as f64);
    Ok(())
}
