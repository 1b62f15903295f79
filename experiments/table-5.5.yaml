# The seed's Table 5.5: the time-critical push (5 s of simulated time; every policy call
# holds the robot for its latency, which is charged to the clock) -- again, on dpkit's default
# recipe, with each policy paying for its own network evaluations (issue 29):
#   dpkit experiment experiments/table-5.5.yaml --size small --out runs/table-5.5-small --publish benchmarks/results
# (run from the repository root; the table in docs/results.md is rendered from
# benchmarks/results/table-5.5-small.json by scripts/render_results.py)
# Policies: the teacher at K = 10, 4, 2, 1; the seed's Dest3 (experiments/distill-progressive-seed.yaml:
# sample space, V4 0.2 hard / 0.8 teacher, 100 -> 1 in six stages; its 3-step stage at K = 2 is
# the seed's "Dest3 - 2 steps"); dpkit's default progressive student at 1 and 2 steps; consistency
# distillation at 1 and 3; the adaptive teacher (coverage, and confidence probed by the 1-step
# student; K from 2 to 10). Latency: the `rtx3080-seed` profile (a + b * NFE through the seed's
# 0.154 s at K = 10 and ~0.053 s at K = 2) and this machine's (benchmarks/latency_profile.py,
# 2-core CPU, tiny state preset; run from the repository root), each with sync, async and rtc
# execution (rtc for the policies that sample in K >= 2 steps: for a 1-step student rtc is async,
# exactly; the adaptive wrapper runs rtc as async -- docs/realtime.md).
# Deviations from the seed, on purpose: dpkit's default recipe (relative EE actions, x0 prediction,
# tiny state U-Net), where the seed recorded joint angles and trained a 63 M image policy. Further
# training seeds: --set seed=N --out runs/table-5.5-small-seedN (N = 1, 2 published: the same
# demonstrations and evaluation episodes; table-5.5-small-seedN.json; --until tc-rtx-rtc-spread-rest
# skips this machine's profile).
name: table-5.5
sizes:
  small: {seed: 0, unet_dims: [32, 64, 128], demos: 400, preset: tiny, train_steps: 15000, episodes: 500, cpu_episodes: 200,
          workers: 2, epochs_scale: 0.1, cpu_profile: benchmarks/results/latency_profile_cpu_tiny_state.json}
  full:  {seed: 0, unet_dims: [256, 512, 1024], demos: 400, preset: chi2023, train_steps: 200000, episodes: 1000, cpu_episodes: 1000,
          workers: 8, epochs_scale: 1.0, cpu_profile: benchmarks/results/latency_profile_cpu_tiny_state.json}
steps:
  - record: {name: demos, variant: time-critical, expert: fast, env: {action_mode: ee_rel}, episodes: "${demos}",
             seed: 0, workers: "${workers}"}
  - train: {name: teacher, data: demos, preset: "${preset}", obs: [state], seed: "${seed}",
            policy: {unet: {down_dims: "${unet_dims}"}}, train: {steps: "${train_steps}"}}
  - distill: {name: dest3, teacher: teacher, config: distill-progressive-seed.yaml, epochs_scale: "${epochs_scale}",
              seed: "${seed}"}
  - distill: {name: student, teacher: teacher, epochs_scale: "${epochs_scale}", seed: "${seed}"}
  - distill: {name: cd, teacher: teacher, config: distill-consistency.yaml, epochs_scale: "${epochs_scale}", seed: "${seed}"}
  - adapt: {name: cov, policy: teacher, adaptive: {source: coverage, base_steps: 2, max_steps: 10}}
  - adapt: {name: conf, policy: teacher, prober: student,
            adaptive: {source: confidence, base_steps: 2, max_steps: 10, probes: 2, probe_steps: 1,
                       disagreement_scale: 0.02}}
  # reference: the teacher when thinking is free
# (&all / &guided name the policies once; the rtc steps take the guidable ones, K >= 2)
  - eval: {name: tc-free, checkpoints: ["teacher@10"], names: [teacher-K10-no-latency], variant: time-critical,
           latency: none, episodes: "${episodes}", workers: "${workers}"}
  # ... and at fewer steps: what more steps buy when they cost nothing (what adaptive K can trade)
  - eval: {name: tc-free-k, checkpoints: ["teacher@4", "teacher@2", "teacher@1"],
           names: [teacher-K4-no-latency, teacher-K2-no-latency, teacher-K1-no-latency], variant: time-critical,
           latency: none, episodes: "${episodes}", workers: "${workers}"}
  # ... and the students when thinking is free: what distillation kept of each seed's teacher
  # (issue 31's distillation goals, on this task)
  - eval: {name: tc-free-students, checkpoints: [dest3, "dest3/steps-3@2", student, "student/steps-2", "cd@1", "cd@3"],
           names: [dest3-1-step-no-latency, dest3-2-steps-no-latency, student-1-step-no-latency,
                   student-2-steps-no-latency, consistency-1-no-latency, consistency-3-no-latency],
           variant: time-critical, latency: none, episodes: "${episodes}", workers: "${workers}"}
  # dpkit's default student at 0.03 and 0.02 x the seed's epochs (about a tenth of the teacher's
  # training time: the issue's cost goal) instead of 0.1 x
  - distill: {name: student-fast, teacher: teacher, epochs_scale: 0.03, seed: "${seed}"}
  - eval: {name: tc-free-fast, checkpoints: [student-fast, "student-fast/steps-2"],
           names: [student-fast-1-step-no-latency, student-fast-2-steps-no-latency],
           variant: time-critical, latency: none, episodes: "${episodes}", workers: "${workers}"}
  - distill: {name: student-faster, teacher: teacher, epochs_scale: 0.02, seed: "${seed}"}
  - eval: {name: tc-free-faster, checkpoints: [student-faster, "student-faster/steps-2"],
           names: [student-faster-1-step-no-latency, student-faster-2-steps-no-latency],
           variant: time-critical, latency: none, episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-sync, checkpoints: &all ["teacher@10", "teacher@4", "teacher@2", "teacher@1", dest3, "dest3/steps-3@2", student, "student/steps-2", "cd@1", "cd@3", cov, conf],
           names: &all-names [teacher-K10, teacher-K4, teacher-K2, teacher-K1, dest3-1-step, dest3-2-steps, student-1-step, student-2-steps, consistency-1, consistency-3, adaptive-coverage, adaptive-confidence],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: sync,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-async, checkpoints: *all,
           names: *all-names,
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: async, seam_spread: false,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-rtc, checkpoints: &guided ["teacher@10", "teacher@4", "teacher@2", "dest3/steps-3@2", "student/steps-2", "cd@3"],
           names: &guided-names [teacher-K10, teacher-K4, teacher-K2, dest3-2-steps, student-2-steps, consistency-3],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: rtc, seam_spread: false,
           episodes: "${episodes}", workers: "${workers}"}
  # dpkit up to stop 38, on the same episodes:
  # async without the seam correction of relative actions, and rtc with it off and the committed
  # positions of the finished chunk set to their targets (docs/realtime.md)
  - eval: {name: tc-rtx-async-plain, checkpoints: ["teacher@10", "teacher@2", student, "student/steps-2"],
           names: [teacher-K10, teacher-K2, student-1-step, student-2-steps],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: async, reanchor: false,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-rtc-plain, checkpoints: ["teacher@10", "teacher@2", "student/steps-2"],
           names: [teacher-K10, teacher-K2, student-2-steps],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: rtc, reanchor: false,
           rtc_finish: committed, episodes: "${episodes}", workers: "${workers}"}
  # the seam correction spread over the next actions where the env's step limit would clip it
  # (seam_spread; tc-rtx-async and tc-rtx-rtc above keep the correction on one action, as
  # dpkit did up to stop 40, so each policy has both on the same episodes)
  - eval: {name: tc-rtx-async-spread, checkpoints: ["teacher@10", "teacher@4", "teacher@2"],
           names: [teacher-K10, teacher-K4, teacher-K2],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: async, seam_spread: true,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-rtc-spread, checkpoints: ["teacher@10", "teacher@4", "teacher@2"],
           names: [teacher-K10, teacher-K4, teacher-K2],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: rtc, seam_spread: true,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-async-spread-more, checkpoints: ["teacher@1", student, conf],
           names: [teacher-K1, student-1-step, adaptive-confidence],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: async, seam_spread: true,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-async-spread-rest, checkpoints: [dest3, "dest3/steps-3@2", "student/steps-2", "cd@1", "cd@3", cov],
           names: [dest3-1-step, dest3-2-steps, student-2-steps, consistency-1, consistency-3, adaptive-coverage],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: async, seam_spread: true,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-rtx-rtc-spread-rest, checkpoints: ["dest3/steps-3@2", "student/steps-2", "cd@3"],
           names: [dest3-2-steps, student-2-steps, consistency-3],
           variant: time-critical, latency: profile, latency_profile: "rtx3080-seed", execution: rtc, seam_spread: true,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: tc-cpu-sync, checkpoints: *all,
           names: *all-names,
           variant: time-critical, latency: profile, latency_profile: "${cpu_profile}", execution: sync,
           episodes: "${cpu_episodes}", workers: "${workers}"}
  - eval: {name: tc-cpu-async, checkpoints: *all,
           names: *all-names,
           variant: time-critical, latency: profile, latency_profile: "${cpu_profile}", execution: async, seam_spread: false,
           episodes: "${cpu_episodes}", workers: "${workers}"}
  - eval: {name: tc-cpu-rtc, checkpoints: *guided,
           names: *guided-names,
           variant: time-critical, latency: profile, latency_profile: "${cpu_profile}", execution: rtc, seam_spread: false,
           episodes: "${cpu_episodes}", workers: "${workers}"}
  # ... and with dpkit's default execution since stop 41 (the seam correction spread)
  - eval: {name: tc-cpu-async-spread, checkpoints: *all,
           names: *all-names,
           variant: time-critical, latency: profile, latency_profile: "${cpu_profile}", execution: async, seam_spread: true,
           episodes: "${cpu_episodes}", workers: "${workers}"}
  - eval: {name: tc-cpu-rtc-spread, checkpoints: *guided,
           names: *guided-names,
           variant: time-critical, latency: profile, latency_profile: "${cpu_profile}", execution: rtc, seam_spread: true,
           episodes: "${cpu_episodes}", workers: "${workers}"}
  - report: {name: report, results: [tc-rtx-sync, tc-rtx-async, tc-rtx-rtc, tc-free],
             title: "Table 5.5: time-critical push (5 s), rtx3080-seed latency profile"}
