//! A matrix row's measurements and the tables and fronts made of them.

use serde::Serialize;

/// One row's measurements.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RowResult {
    /// Short label.
    pub label: String,
    /// Backend kind (`svd`, `sh`).
    pub backend: String,
    /// The specification with its options ([`super::RowSpec::full_spec`]): given to
    /// `plf-eval encode --backend`, it writes this row's file.
    pub spec: String,
    /// The representation's parameters.
    pub parameters: String,
    /// Colour model (`rgb`, `yiq`).
    pub color: String,
    /// What the row is: `baseline`, `paper` (the paper's pipeline) or `option`.
    pub role: String,
    /// Resampling targets actually used: grid cells (SVD) or sphere directions (SH).
    pub resampling_count: usize,
    /// Bytes of the `.plf` file.
    pub file_bytes: u64,
    /// KiB of the `.plf` file.
    pub file_kib: f64,
    /// File bytes per point.
    pub bytes_per_point: f64,
    /// Mean rank over points and channels (SVD).
    pub mean_rank: Option<f64>,
    /// Largest rank (SVD).
    pub max_rank: Option<u16>,
    /// Wall time of the encode (resample and fit every point, all threads), seconds.
    pub encode_s: f64,
    /// Batch reconstruction of every point for one eye, one thread: median ns per point.
    pub reconstruct_ns_per_point: f64,
    /// The same on every thread of the pool.
    pub reconstruct_ns_per_point_all_threads: f64,
    /// The headline: PSNR at held-out directions on display values (peak 1, clamped), dB: the
    /// mean over held-out views of each view's PSNR when the ground truth comes in views (a
    /// dataset's test split, as image-based papers average over test images), else pooled.
    pub psnr_heldout_db: f64,
    /// PSNR on display values pooled over every held-out direction, dB.
    pub psnr_heldout_pooled_db: f64,
    /// Held-out views averaged in the headline (0: pooled over directions).
    pub heldout_views: usize,
    /// PSNR at held-out directions on linear values (peak 1, clamped), dB.
    pub psnr_heldout_linear_db: f64,
    /// RMSE at held-out directions of the field's values (unclamped).
    pub rmse_heldout: f64,
    /// PSNR at the training directions on display values, dB.
    pub psnr_train_db: f64,
    /// RMSE at the training directions.
    pub rmse_train: f64,
    /// RMSE at held-out directions of the worst point.
    pub worst_point_rmse_heldout: f64,
    /// Index of that point.
    pub worst_point: usize,
    /// The paper's size for this row (Figure 3, sphere only), KB.
    pub paper_kb: Option<f64>,
    /// Our KiB over the paper's KB.
    pub ratio_to_paper: Option<f64>,
    /// On the Pareto front of held-out PSNR against reconstruction time.
    pub pareto_time: bool,
    /// On the Pareto front of held-out PSNR against bytes per point.
    pub pareto_size: bool,
}

/// Mark the rows on the Pareto front (higher held-out PSNR for no more cost) of a cost.
pub fn mark_pareto(rows: &mut [RowResult]) {
    let front = |rows: &[RowResult], cost: &dyn Fn(&RowResult) -> f64| -> Vec<bool> {
        rows.iter()
            .map(|r| {
                !rows.iter().any(|o| {
                    cost(o) <= cost(r)
                        && o.psnr_heldout_db >= r.psnr_heldout_db
                        && (cost(o) < cost(r) || o.psnr_heldout_db > r.psnr_heldout_db)
                })
            })
            .collect()
    };
    let t = front(rows, &|r| r.reconstruct_ns_per_point);
    let s = front(rows, &|r| r.bytes_per_point);
    for (i, r) in rows.iter_mut().enumerate() {
        r.pareto_time = t[i];
        r.pareto_size = s[i];
    }
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or(String::new(), |x| format!("{x:.digits$}"))
}

/// The Markdown table: the headline (PSNR at held-out directions on display values) and the
/// size first, then the other accuracy figures, then time.
pub fn to_markdown(rows: &[RowResult]) -> String {
    let mut s = String::from(
        "| row | PSNR held-out dB (display) | B/point | file KiB | PSNR held-out dB (linear) | RMSE held-out | PSNR train dB | worst point RMSE | resampled | mean rank | max rank | encode s | recon ns/pt (1 thread) | recon ns/pt (all) | paper KB | ours/paper | Pareto (time, size) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for r in rows {
        let pareto = match (r.pareto_time, r.pareto_size) {
            (true, true) => "time, size",
            (true, false) => "time",
            (false, true) => "size",
            (false, false) => "",
        };
        s.push_str(&format!(
            "| {} | {:.2} | {:.1} | {:.1} | {:.2} | {:.4} | {:.2} | {:.4} | {} | {} | {} | {:.2} | {:.1} | {:.1} | {} | {} | {} |\n",
            r.label,
            r.psnr_heldout_db,
            r.bytes_per_point,
            r.file_kib,
            r.psnr_heldout_linear_db,
            r.rmse_heldout,
            r.psnr_train_db,
            r.worst_point_rmse_heldout,
            r.resampling_count,
            opt(r.mean_rank, 2),
            r.max_rank.map_or(String::new(), |k| k.to_string()),
            r.encode_s,
            r.reconstruct_ns_per_point,
            r.reconstruct_ns_per_point_all_threads,
            opt(r.paper_kb, 0),
            opt(r.ratio_to_paper, 2),
            pareto
        ));
    }
    s
}

/// The CSV table (one row per line, the JSON field names as header).
pub fn to_csv(rows: &[RowResult]) -> String {
    let mut s = String::from(
        "label,backend,spec,parameters,color,resampling_count,file_bytes,file_kib,bytes_per_point,mean_rank,max_rank,encode_s,reconstruct_ns_per_point,reconstruct_ns_per_point_all_threads,psnr_heldout_db,psnr_heldout_pooled_db,heldout_views,psnr_heldout_linear_db,rmse_heldout,psnr_train_db,rmse_train,worst_point_rmse_heldout,worst_point,paper_kb,ratio_to_paper,pareto_time,pareto_size\n",
    );
    let q = |t: &str| format!("\"{}\"", t.replace('"', "\"\""));
    for r in rows {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.3},{:.3},{},{},{:.4},{:.3},{:.3},{:.4},{:.4},{},{:.4},{:.6},{:.4},{:.6},{:.6},{},{},{},{},{}\n",
            q(&r.label),
            r.backend,
            q(&r.spec),
            q(&r.parameters),
            r.color,
            r.resampling_count,
            r.file_bytes,
            r.file_kib,
            r.bytes_per_point,
            opt(r.mean_rank, 4),
            r.max_rank.map_or(String::new(), |k| k.to_string()),
            r.encode_s,
            r.reconstruct_ns_per_point,
            r.reconstruct_ns_per_point_all_threads,
            r.psnr_heldout_db,
            r.psnr_heldout_pooled_db,
            r.heldout_views,
            r.psnr_heldout_linear_db,
            r.rmse_heldout,
            r.psnr_train_db,
            r.rmse_train,
            r.worst_point_rmse_heldout,
            r.worst_point,
            opt(r.paper_kb, 0),
            opt(r.ratio_to_paper, 4),
            r.pareto_time,
            r.pareto_size
        ));
    }
    s
}
