# Fig. 3's SOGMP and SOGMP++ (docs/results.md, session 8): the 24,000 / 32,000-window models of commit 060cec9,
# which every baseline is compared with. Sourced by deploy/cpu/fig3_scenarios.sh (or by hand), so every run
# takes the same two files out of git.
#
#     . deploy/fig3_models.sh; fig3_lobby_models DIR      # -> DIR/sogmp_1500.pt, DIR/sogmp_pp_2000.pt
fig3_lobby_models() {
    mkdir -p "$1" && git show 060cec9:models/sogmp.pt > "$1/sogmp_1500.pt" \
        && git show 060cec9:models/sogmp_pp.pt > "$1/sogmp_pp_2000.pt"
}
