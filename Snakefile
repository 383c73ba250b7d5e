# facemodes: the whole pipeline as one DAG. Stages live in workflow/rules/, the science in src/facemodes/.
from snakemake.utils import min_version

min_version("9.0")


configfile: os.path.join(workflow.basedir, "config", "config.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"


# The embedded phantom is made by the workflow only when no dataset is given.
if IS_PHANTOM:

    include: "workflow/rules/phantom.smk"


include: "workflow/rules/calibrate.smk"
include: "workflow/rules/measure.smk"
include: "workflow/rules/repair.smk"
include: "workflow/rules/modes.smk"
include: "workflow/rules/coding.smk"
include: "workflow/rules/sequence.smk"
include: "workflow/rules/population.smk"
include: "workflow/rules/avatar.smk"
include: "workflow/rules/report.smk"


rule all:
    default_target: True
    input:
        all_outputs(),
