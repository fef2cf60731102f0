"""3-D recordings of a run over time: Rerun (``.rrd``) and Foxglove (``.mcap``) files (docs/visualisation.md).

:class:`letvic.viz.record.recorder.Recorder` is the entry point (``add_frame`` per vehicle frame, ``close``);
:mod:`~letvic.viz.record.content` builds the format-free frame content, :mod:`~letvic.viz.record.rerun_file`
and :mod:`~letvic.viz.record.mcap_file` write it. Both libraries are the optional extra ``viz3d``.
"""

#: how to install the libraries of both formats (named in the error when one is missing)
INSTALL_HINT = 'pip install -e ".[viz3d]"'
