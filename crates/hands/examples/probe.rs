fn main() {
    let a = image::open(".cache/zidane.jpg").unwrap().to_rgb8();
    let b = image::open("/tmp/zidane_cv2.png").unwrap().to_rgb8();
    let mut hist = [0usize; 256];
    for (p, q) in a.pixels().zip(b.pixels()) {
        for k in 0..3 { hist[(p.0[k] as i32 - q.0[k] as i32).unsigned_abs() as usize] += 1; }
    }
    println!("{:?}", &hist[..8]);
}
