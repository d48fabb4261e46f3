import pytest
import torch

from lightning_modules.objectives.best_of_many import best_of_many, kept_count
from lightning_modules.objectives.optimistic_buffer import OptimisticBuffer


def test_ids_argmin_passes_gradient_only_through_the_best_sample():
    losses = torch.tensor([[3.0, 1.0, 2.0], [0.5, 4.0, 0.7]], requires_grad=True)
    result = best_of_many(losses, "ids")  # alpha = 1/N
    assert result.loss.item() == pytest.approx((1.0 + 0.5) / 2)
    result.loss.backward()
    torch.testing.assert_close(losses.grad, torch.tensor([[0.0, 0.5, 0.0], [0.5, 0.0, 0.0]]))
    assert result.best_index.tolist() == [1, 0]
    assert result.chosen.tolist() == [[False, True, False], [True, False, False]]


def test_ids_top_alpha_keeps_floor_alpha_n_lowest():
    losses = torch.tensor([[5.0, 1.0, 4.0, 2.0, 3.0]], requires_grad=True)
    result = best_of_many(losses, "ids", alpha=0.6)  # floor(0.6 * 5) = 3 -> {1, 2, 3}
    assert result.loss.item() == pytest.approx((1 + 2 + 3) / 3)
    result.loss.backward()
    torch.testing.assert_close(losses.grad, torch.tensor([[0.0, 1 / 3, 0.0, 1 / 3, 1 / 3]]))
    assert kept_count(5, 0.6) == 3 and kept_count(4, 0.25) == 1 and kept_count(3, 0.99) == 2


def test_ids_with_alpha_one_equals_the_mean_and_its_gradient():
    torch.manual_seed(0)
    a = torch.rand(4, 6, requires_grad=True)
    b = a.detach().clone().requires_grad_(True)
    ids, mean = best_of_many(a, "ids", alpha=1.0), best_of_many(b, "mean")
    torch.testing.assert_close(ids.loss, mean.loss)
    torch.testing.assert_close(ids.loss, a.mean())
    ids.loss.backward()
    mean.loss.backward()
    torch.testing.assert_close(a.grad, b.grad)
    torch.testing.assert_close(a.grad, torch.full_like(a, 1 / 24))


def test_snn_weights_are_the_detached_softmax_of_negative_losses():
    losses = torch.tensor([[1.0, 2.0, 4.0]], requires_grad=True)
    result = best_of_many(losses, "snn", temperature=0.5)
    e = torch.exp(-torch.tensor([1.0, 2.0, 4.0]) / 0.5)
    expected = e / e.sum()
    torch.testing.assert_close(result.weights[0], expected)
    assert not result.weights.requires_grad
    result.loss.backward()
    # detached weights: d loss / d L_i = w_i / batch, with no softmax-derivative term
    torch.testing.assert_close(losses.grad[0], expected)


@pytest.mark.parametrize("alpha", [0.0, 1.5])
def test_out_of_range_alpha_is_rejected(alpha):
    with pytest.raises(ValueError, match="alpha"):
        best_of_many(torch.ones(2, 3), "ids", alpha=alpha)


def test_buffer_keeps_the_most_recent_values_and_samples_only_filled_slots():
    buffer = OptimisticBuffer(capacity=3, dim=2)
    with pytest.raises(RuntimeError, match="empty"):
        buffer.sample((1,))
    buffer.push(torch.tensor([[1.0, 1.0], [2.0, 2.0]]))
    assert len(buffer) == 2
    assert set(buffer.sample((200,))[:, 0].tolist()) == {1.0, 2.0}
    buffer.push(torch.tensor([[3.0, 3.0], [4.0, 4.0]]))  # overwrites the oldest (1)
    assert len(buffer) == 3
    assert set(buffer.sample((300,))[:, 0].tolist()) == {2.0, 3.0, 4.0}
    buffer.push(torch.arange(10.0).repeat(2, 1).T)  # more than capacity: the last 3 survive
    assert set(buffer.values[:, 0].tolist()) == {7.0, 8.0, 9.0}


def test_buffer_state_round_trips_through_a_state_dict():
    a = OptimisticBuffer(capacity=4, dim=3)
    a.push(torch.randn(6, 3))
    b = OptimisticBuffer(capacity=4, dim=3)
    b.load_state_dict(a.state_dict())
    torch.testing.assert_close(a.values, b.values)
    assert len(b) == 4 and int(b.next_slot) == int(a.next_slot)
    g1, g2 = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    torch.testing.assert_close(a.sample((5,), generator=g1), b.sample((5,), generator=g2))
