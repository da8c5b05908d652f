"""experiments/profile_update.py: kernels attributed to the update's named scopes, per update."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent.parent / "experiments"))
import profile_update  # noqa: E402

HLO = """ENTRY %main (x: f32[4]) -> f32[4] {
  %fusion.3 = f32[4]{0} fusion(f32[4]{0} %x), kind=kLoop, calls=%f, metadata={op_name="jit(p)/while/body/critic_step/dot_general"}
  %cublas-gemm.1 = f32[4]{0} custom-call(%fusion.3), metadata={op_name="jit(p)/td_target/critic_step/mul"}
  ROOT %copy = f32[4]{0} copy(f32[4]{0} %cublas-gemm.1), metadata={op_name="jit(p)/while/body/add"}
  %tuple = (f32[4]{0}) tuple(%copy)
}
"""


def test_each_instruction_gets_the_innermost_scope_it_was_traced_in():
    assert profile_update.op_scopes(HLO) == {"fusion.3": "critic_step", "cublas-gemm.1": "critic_step",
                                             "copy": "other"}


def test_the_summary_is_per_update_and_lists_the_largest_kernels_first():
    events = [("fusion.3", "k", 3000.0), ("fusion.3", "k", 1000.0), ("copy", "c", 500.0), ("", "memcpy", 100.0)]
    by_scope, kernels = profile_update.summarise(events, {"fusion.3": "critic_step", "copy": "other"}, updates=2)
    assert by_scope["critic_step"] == (1.0, 2.0) and by_scope["other"] == (0.5, 0.25)
    assert [k for k, *_ in kernels] == ["fusion.3", "copy", "memcpy"]
    assert kernels[0] == ("fusion.3", "critic_step", 1.0, 2.0)


def test_kernels_in_a_command_buffer_are_listed_by_name_and_the_report_says_how_to_attribute_them():
    events = [("command_buffer_9", "loop_add_fusion_2", 3000.0), ("command_buffer_9", "sm90_gemm", 1000.0),
              ("command_buffer_9", "sm90_gemm", 1000.0), ("fusion.3", "k", 1000.0)]
    by_scope, kernels = profile_update.summarise(events, {"fusion.3": "critic_step"}, updates=1)
    assert by_scope[profile_update.IN_COMMAND_BUFFER] == (3, 5.0) and by_scope["critic_step"] == (1, 1.0)
    assert kernels[:2] == [("loop_add_fusion_2 [command_buffer_9]", profile_update.IN_COMMAND_BUFFER, 1, 3.0),
                           ("sm90_gemm [command_buffer_9]", profile_update.IN_COMMAND_BUFFER, 2, 2.0)]
    text = "\n".join(profile_update.report_lines("v", {"wall_us": 6.0, "by_scope": by_scope, "kernels": kernels,
                                                       "source": "device planes"}, top=5))
    assert "83% of the kernel time ran inside XLA's command buffers" in text and "--command-buffers off" in text


@pytest.fixture(scope="module")
def quick_profile(tmp_path_factory):
    out = tmp_path_factory.mktemp("profile") / "profile.md"
    return profile_update.main(["--quick", "--out", str(out)])["pddpg"], out.read_text()


def test_a_real_trace_finds_kernels_in_every_part_of_an_update(quick_profile):
    result, text = quick_profile
    # On the CPU the traced events are XLA's thunks; each part of the update launches some.
    for scope in ("replay_sample", "td_target", "critic_step", "actor_step", "soft_targets", "replay_update"):
        kernels, us = result["by_scope"][scope]
        assert kernels >= 1 and us > 0, scope
    # The two gradient steps launch the networks' many ops, the priority write a few. (Counts, not times: on a
    # busy CPU one 600-us scatter in replay_update once outlasted the whole critic step, 2026-12-22.)
    steps = min(result["by_scope"]["critic_step"][0], result["by_scope"]["actor_step"][0])
    assert steps > 4 * result["by_scope"]["replay_update"][0], result["by_scope"]
    assert result["wall_us"] > 0 and "| critic_step |" in text and "largest kernels" in text
    assert "Traced: host events (the trace has no device plane)." in text  # the CPU has none
