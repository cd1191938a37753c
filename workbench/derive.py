"""``workbench derive``: the derivation of one robot (placeholder while it is built)."""
import click


@click.command("derive")
@click.option("--robot", "source", default="thesis-arm", show_default=True)
def derive_command(source):
    """Derive the symbolic model of a robot."""
    from .robots import load_robot

    r = load_robot(source)
    s = r.symbolic()
    for k, v in s.operation_counts().items():
        click.echo(f"{k}: {v}")
