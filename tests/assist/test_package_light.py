import subprocess
import sys


def test_importing_assist_loads_no_model_library():
    code = ("import sys, tmm_prob.assist, tmm_prob.cli.assist; "
            "print(','.join(m for m in ('torch', 'transformers', 'sentence_transformers') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


def test_activity_map_shipped_with_the_package(activity_map):
    assert len(activity_map.object_classes) == 43
    assert activity_map.activities["brushing teeth"] == {"toothbrush", "toothpaste"}
    assert activity_map.name("remotecontrol") == "remote control"
    assert activity_map.paper_reference["active_assistance_table"]["rows"]["random"]["f1"] == 0.14
