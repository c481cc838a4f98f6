//! temp
use boxpush_analyst::*;
use std::path::Path;
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = Path::new("/tmp/analyst-figs");
    std::fs::create_dir_all(out)?;
    for (name, p) in [("strong", EntropyParams::default()), ("weak", EntropyParams::paper_weak())] {
        let t = EntropyTable::compute(&p)?;
        write_entropy_csv(&t, &out.join(format!("{name}.csv")))?;
        plot_rotation_distributions(&t, &(2..=10).collect::<Vec<_>>(), &out.join(format!("{name}_fig3a.png")))?;
        plot_total_entropy(&t, &out.join(format!("{name}_fig3b.png")))?;
        plot_effective_entropy(&t, &out.join(format!("{name}_fig7.png")))?;
        println!("{name}: {:?}", t.optimal_team_size());
        for r in t.rows() { println!("{} {:.16} {:.16} {:.6} {:.6}", r.team_size, r.total_entropy_bits, r.effective_entropy_bits, r.mc_effective_entropy_bits, r.mc_standard_error_bits); }
    }
    let f = FieldDrawing { title: None, width_m: 24.0, height_m: 10.0, disc_centre_m: (12.0, 5.0), disc_radius_m: 2.0, finish_x_m: 21.0, goal_m: (22.5, 5.0),
        box_corners_m: [(3.5, 3.0), (4.5, 3.0), (4.5, 7.0), (3.5, 7.0)],
        extra_polygons: vec![LabelledPolygon { label: "R1".into(), corners_m: vec![(4.5, 5.0), (5.0, 5.0), (5.0, 7.0), (4.5, 7.0)] }] };
    plot_field(&out.join("field.png"), &f)?;
    Ok(())
}
